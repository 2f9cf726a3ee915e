// CelHairToon: the paper's cel shading (section 7.2, eqs. 18-26), evaluated in the
// head-local frame (E_x, E_y, E_z; E_z = head up).
//
//   V_latitude  = V . E_z                                             (19)
//   V_longitude = sqrt((V . E_x)^2 + (V . E_y)^2)                      (20)
//   I_specular  = N_lat L_lat + N_long L_long                          (18)
//   I_latitude  = 0.5 (N_lat + 1)                                      (22)
//   I_longitude = 0.5 (L.E_x/L_h N.E_x/N_h + L.E_y/L_h N.E_y/N_h + 1)  (23)
//   I_diffuse   = I_latitude I_longitude                               (21)
//   C = C_specular + C_diffuse                                         (24)
//   C_specular = c_specular if t_specular < I_specular else 0          (25)
//   C_diffuse  = c_diffuse if t_diffuse < I_diffuse else c_shade       (26)
//
// N is the outward unit normal, L the unit vector towards a light; L_h and N_h are
// the longitudes (20). Where a longitude is zero (a vector along E_z) its
// horizontal direction is undefined and its term of (23) is taken as 0. With
// several lights each intensity is the largest over the lights (a point is lit
// when any light lights it); with one light this is the paper exactly.
#pragma once

#include <algorithm>
#include <cmath>

namespace celhair::render {

// Every value comes from Python (render/toon.py), whose defaults are the shader
// definition's (schemas/shaderDefs.usda); none is defaulted here.
struct ToonMaterial {
  float t_specular = 0.0f;
  float t_diffuse = 0.0f;
  float c_specular[3] = {0.0f, 0.0f, 0.0f};  // scene-linear RGB
  float c_diffuse[3] = {0.0f, 0.0f, 0.0f};
  float c_shade[3] = {0.0f, 0.0f, 0.0f};
};

struct HeadFrame {
  float ex[3] = {1, 0, 0};
  float ey[3] = {0, 1, 0};
  float ez[3] = {0, 0, 1};
};

struct ToonIntensities {
  float specular, diffuse, latitude, longitude;
};

inline float dot3(const float a[3], const float b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

// Intensities of eqs. 18-23 for one light direction `l` (unit, towards the light).
inline ToonIntensities toon_intensities(const float n[3], const float l[3], const HeadFrame& f) {
  const float nx = dot3(n, f.ex), ny = dot3(n, f.ey), nz = dot3(n, f.ez);
  const float lx = dot3(l, f.ex), ly = dot3(l, f.ey), lz = dot3(l, f.ez);
  const float n_long = std::sqrt(nx * nx + ny * ny);
  const float l_long = std::sqrt(lx * lx + ly * ly);
  ToonIntensities out;
  out.specular = nz * lz + n_long * l_long;
  out.latitude = 0.5f * (nz + 1.0f);
  float horizontal = 0.0f;
  if (n_long > 0.0f && l_long > 0.0f)
    horizontal = (lx / l_long) * (nx / n_long) + (ly / l_long) * (ny / n_long);
  out.longitude = 0.5f * (horizontal + 1.0f);
  out.diffuse = out.latitude * out.longitude;
  return out;
}

// Intensities over several lights (`lights`: count * 3 floats, unit vectors).
inline ToonIntensities toon_intensities(const float n[3], const float* lights, int count,
                                        const HeadFrame& f) {
  ToonIntensities best = toon_intensities(n, lights, f);
  for (int i = 1; i < count; ++i) {
    ToonIntensities t = toon_intensities(n, lights + 3 * i, f);
    best.specular = std::max(best.specular, t.specular);
    best.longitude = std::max(best.longitude, t.longitude);
    best.diffuse = std::max(best.diffuse, t.diffuse);
  }
  return best;
}

// Colour of eqs. 24-26.
inline void toon_colour(const ToonIntensities& i, const ToonMaterial& m, float rgb[3]) {
  const bool highlight = m.t_specular < i.specular;
  const bool lit = m.t_diffuse < i.diffuse;
  for (int k = 0; k < 3; ++k) {
    rgb[k] = (highlight ? m.c_specular[k] : 0.0f) + (lit ? m.c_diffuse[k] : m.c_shade[k]);
  }
}

}  // namespace celhair::render
