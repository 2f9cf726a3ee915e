"""The mass-spring hair simulator, writing time-sampled points into a layer of its own."""
