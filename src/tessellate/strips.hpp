// Tessellation stage 4: strips. Each sample of a curve is projected to a screen-space ribbon vertex
// (pixels, depth, half-width) with its opacity (strand or primvar, the filters' weight, thinner than
// min_width_px: widened and fainter), and its shading inputs go to the shader (shade_step.hpp): the
// colour, the tangent and the self-shadow normal (none in a light's view, HairInput::shade false). A sample that fails to project ends the strip; a
// segment crossing the near plane is cut on it (a vertex at the plane, evaluated from the rows), not
// dropped. Strips of fewer than two vertices draw nothing. The samples come in evaluated (their
// positions, widths and shadow values): samples at another shutter time make that time's strips (a
// motion-blur copy: its share of the opacity is in the material's weight, its authored normals go
// through the rows' matrix).
#pragma once
#include <vector>

#include "common/records.hpp"
#include "common/ribbon_buffer.hpp"
#include "tessellate/curve_rows.hpp"
#include "tessellate/material.hpp"
#include "tessellate/shade_step.hpp"

namespace hairusd {

// What every curve's strips of one call read.
struct StripSetup {
    const HairInput& in;
    const TessellateOptions& opt;
    const HairPrimvars& primvars;
    const ViewParams& view;
};

// Appends the strips of the loaded curve (rows) through `samples` to R, and their shading inputs
// to the shader (in R's order); counts samples, clipped samples and segments. True when any strip drew.
bool build_strips(const StripSetup& setup, const CurveRows& rows, const CurveMaterial& material,
                  const std::vector<Sample>& samples, RibbonPart& R, RibbonShader& shader, TessellateStats& stats);

}  // namespace hairusd
