/*
 * ds_export_prelude.h: force-included (-include) first in every translation unit of a native
 * FMU's shared library. The engine header marks its API for export; inside an FMU only the
 * fmi2* functions may be exported, so the engine's DS_API is emptied here (the header's
 * include guard keeps later #includes from redefining it) and the library is compiled with
 * hidden visibility by default.
 */
#ifndef DRILLSIM_EXPORT_PRELUDE_H
#define DRILLSIM_EXPORT_PRELUDE_H
#include "drillsim_engine.h"
#undef DS_API
#define DS_API
#endif
