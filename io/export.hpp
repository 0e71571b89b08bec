// Getting a run out of its HDF5 file: every table as CSV (`fjdem export`) and the report of
// figures (`fjdem report`, drawn by scripts/report/report.py).
#pragma once
#include <string>
#include <vector>

namespace fjdem {

// Writes RUN_<table>.csv beside RUN.h5 for every table of the file (a group with a `columns`
// attribute, docs/output.md): a header row of the column names, then one line per complete row.
// Each file is written to a temporary name and renamed. Returns the paths, in table order.
// Throws InputError when the file cannot be read.
std::vector<std::string> export_tables(const std::string& h5_path);

// The folder the report of RUN.h5 goes to: RUN_report beside it.
std::string report_folder(const std::string& h5_path);

// Runs the report script (FJDEM_REPORT_SCRIPT, default scripts/report/report.py of the source tree)
// with FJDEM_PYTHON (default /usr/bin/python3: Debian's, with python3-h5py and python3-matplotlib)
// on RUN.h5, writing into report_folder(RUN.h5). Returns the script's exit status. Throws
// InputError when the file or the interpreter is missing.
int run_report(const std::string& h5_path);

}  // namespace fjdem
