// The tables and frames a laboratory test writes (docs/output.md): their columns, and their
// declaration in the output file before it starts. lab/recorder.hpp fills them.
#pragma once
#include <cstddef>
#include <string>
#include <vector>

#include "io/output.hpp"
#include "io/scene.hpp"

namespace fjdem {

// The columns of the time_series and cracks tables, in order.
const std::vector<std::string>& time_series_columns();
const std::vector<std::string>& crack_columns();
// The tables written at the end of the loading stage (docs/output.md): one row of the curve
// analysis, one row per damage stage.
const std::vector<std::string>& curve_analysis_columns();
const std::vector<std::string>& damage_stage_columns();
// The rows /cracks and /ae_events held when each particle frame was written: the XDMF file shows
// those with the frame, and a restart reads them back (events are recorded when they finish,
// which their columns do not tell).
const std::vector<std::string>& frame_row_columns();

// The particle fields of /frames and the joint fields of /joint_frames (docs/output.md).
template <int Dim>
std::vector<FrameField> frame_fields();
const std::vector<RowField>& joint_frame_fields();

// Every table and frame group of a test of `particles` particles that the scene asks for
// (before OutputFile::start()).
template <int Dim>
void define_laboratory_outputs(OutputFile& out, const Scene& scene, std::size_t particles);

}  // namespace fjdem
