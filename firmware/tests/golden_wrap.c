/* Wraps one generated header (labkit_params.h format, firmware/EXPORT.md) as an lk_defaults
 * named GOLDEN_NAME; compiled once per header with -DGOLDEN_HEADER=... -DGOLDEN_NAME=... */
#include "../core/lk_dev.h"
#include GOLDEN_HEADER

const lk_defaults GOLDEN_NAME = {LK_CTRL_TYPE, LK_PARAMS, LK_PARAMS_N, LK_GOLDEN_R,
                                 LK_GOLDEN_Y, LK_GOLDEN_U, LK_GOLDEN_N, 0};
