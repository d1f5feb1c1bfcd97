/* nmpc_defs.h - part of the nmpcgen solver sources (solver/), copied verbatim by nmpcgen generate.
 *
 * The constants of the algorithm sources that are the same for every spec.
 */
#ifndef NMPC_DEFS_H
#define NMPC_DEFS_H

/* QP methods, the values of <NAME>_QP_METHOD (docs/formulation.md, "The QP") */
#define NMPC_QP_RICCATI 1    /* Riccati-based interior point, cost linear in N */
#define NMPC_QP_CONDENSED 2  /* full condensing and a dense interior point */
#define NMPC_QP_ACTIVE_SET 3 /* full condensing and a dual active-set method */

/* kinds of constraint row, the values of the generated row_kind table */
#define NMPC_ROW_INPUT 0  /* input u[index] */
#define NMPC_ROW_RATE 1   /* rate du[index] */
#define NMPC_ROW_OUTPUT 2 /* output y[index] */

#endif /* NMPC_DEFS_H */
