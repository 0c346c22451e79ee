// strapcal: the command-line tool. Subcommands live in apps/cmd_*.cpp.
#include "commands.hpp"

int main(int argc, char** argv) { return strapcal::cli::Main(argc, argv); }
