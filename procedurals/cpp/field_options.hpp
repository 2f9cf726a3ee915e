// The tokens that name a BlobbyField's choices across the Python boundary, in one
// place for every binding: distance "exact" | "paper" (section 6.2.1) and primitive
// "curve" (one per skeleton curve) | "span" (eq. 9 read literally).
#pragma once

#include <stdexcept>
#include <string>

#include "procedurals/cpp/field.hpp"

namespace celhair::procedurals {

// Throws std::invalid_argument (ValueError in Python) on an unknown token.
inline FieldOptions field_options(const std::string& distance, const std::string& primitive) {
  FieldOptions o;
  if (distance == "exact")
    o.distance = DistanceMethod::Exact;
  else if (distance == "paper")
    o.distance = DistanceMethod::Paper;
  else
    throw std::invalid_argument("unknown distance method " + distance + "; use exact or paper");
  if (primitive == "curve")
    o.primitive = Primitive::Curve;
  else if (primitive == "span")
    o.primitive = Primitive::Span;
  else
    throw std::invalid_argument("unknown primitive " + primitive + "; use curve or span");
  return o;
}

// "always" | "long-curves" (CellGrid); std::invalid_argument on another token.
inline CellGrid cell_grid_policy(const std::string& token) {
  if (token == "always") return CellGrid::Always;
  if (token == "long-curves") return CellGrid::LongCurves;
  throw std::invalid_argument("unknown cell grid " + token + "; use always or long-curves");
}

}  // namespace celhair::procedurals
