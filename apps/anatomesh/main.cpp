// The `anatomesh` executable: every command registers itself from apps/anatomesh/commands/*.cpp
// (see command.hpp for how to add one).
#include "command.hpp"

int main(int argc, char** argv) { return anatomesh::cli::run_main(argc, argv); }
