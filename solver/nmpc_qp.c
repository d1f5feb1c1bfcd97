/* nmpc_qp.c - part of the nmpcgen solver sources (solver/), copied verbatim by nmpcgen generate.
 *
 * The QP solver of one instantiation: the parts every method uses (nmpc_qp_common.c), and the method
 * NMPC_QP_METHOD selects. Compiled through a generated <name>_qp.c, which includes <name>_qp.h and
 * nmpc_names.h first.
 */
#include "nmpc_qp_internal.h"

#if !defined(NMPC_QP_METHOD) || !defined(NMPC_N)
#error "nmpc_qp.c is compiled through an instantiation (<name>_qp.c), which defines the sizes and names"
#endif

#include "nmpc_qp_common.c"

#if NMPC_QP_METHOD == NMPC_QP_RICCATI
#include "nmpc_qp_riccati.c"
#elif NMPC_QP_METHOD == NMPC_QP_CONDENSED
#include "nmpc_qp_condensed.c"
#elif NMPC_QP_METHOD == NMPC_QP_ACTIVE_SET
#include "nmpc_qp_active_set.c"
#else
#error "NMPC_QP_METHOD is none of NMPC_QP_RICCATI, NMPC_QP_CONDENSED, NMPC_QP_ACTIVE_SET"
#endif

const char *nmpc_qp_status_string(int status)
{
    switch (status) {
    case NMPC_QP_SUCCESS:
        return "SUCCESS";
    case NMPC_QP_MAXITER:
        return "MAXITER";
    case NMPC_QP_NAN:
        return "NAN";
    case NMPC_QP_INFEASIBLE:
        return "INFEASIBLE";
    case NMPC_QP_FACTORIZATION:
        return "FACTORIZATION";
    case NMPC_QP_STALLED:
        return "STALLED";
    default:
        return "UNKNOWN";
    }
}
