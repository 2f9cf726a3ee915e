"""Depth-camera fingertip tracking and HID devices that author new skeleton curves."""
