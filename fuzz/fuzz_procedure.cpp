// libFuzzer target: procedure JSON (ProcedureFromJsonText, behind LoadProcedure).
#include <cstdlib>

#include "fuzz_main.hpp"
#include "strapcal/procedure.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return strapcal::fuzz::Run(data, size, [](const std::string& text) {
    const strapcal::Procedure p = strapcal::ProcedureFromJsonText(text, "fuzz/procedure.json");
    if (p.steps.empty()) std::abort();
  });
}
