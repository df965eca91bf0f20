#include "anatomesh/core/error.hpp"
#include "anatomesh/core/fs.hpp"

#include <CLI/CLI.hpp>

#include <cstdio>
#include <iostream>

int main(int argc, char** argv) {
  CLI::App app{"anatomesh: anatomical models from medical images"};
  app.set_version_flag("--version", std::string(anatomesh::version()));
  app.require_subcommand(1);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  return 0;
}
