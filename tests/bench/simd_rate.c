/* simd_rate.c - the machine's multiply-add rate for nmpc_bench --kernels, compiled with the flags of the
 * generated C (NMPCGEN_BENCH_C_FLAGS) and -ffp-contract=off, as -std=c99 compiles the generated C: a
 * multiply and a separate add, no FMA. Independent chains, so that the rate is the
 * throughput of the multiply and add units, not the latency of one chain (12 chains and the two operands fit the 16
 * registers of SSE2 and AVX2: more would spill); the widths are GNU vector types (this file only: the
 * generated C stays plain C99). Each returns a sum that depends on every chain, so that none is
 * optimised away; n x 12 chains x width x 2 flops. */
typedef double nmpc_bench_v2 __attribute__((vector_size(16)));
typedef double nmpc_bench_v4 __attribute__((vector_size(32)));

#define NMPC_BENCH_CHAINS(T, init)                                                                   \
    T x0 = init, x1 = x0 + 1, x2 = x0 + 2, x3 = x0 + 3, x4 = x0 + 4, x5 = x0 + 5, x6 = x0 + 6, x7 = x0 + 7; \
    T x8 = x0 + 8, x9 = x0 + 9, x10 = x0 + 10, x11 = x0 + 11;                                      \
    long i;                                                                                          \
    for (i = 0; i < n; ++i) {                                                                        \
        x0 = x0 * a + b; x1 = x1 * a + b; x2 = x2 * a + b; x3 = x3 * a + b;                          \
        x4 = x4 * a + b; x5 = x5 * a + b; x6 = x6 * a + b; x7 = x7 * a + b;                          \
        x8 = x8 * a + b; x9 = x9 * a + b; x10 = x10 * a + b; x11 = x11 * a + b;                      \
    }                                                                                                \
    x0 = x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7 + x8 + x9 + x10 + x11;

/* one element per chain, not vectorised */
__attribute__((noinline, optimize("no-tree-vectorize", "no-tree-slp-vectorize"))) double nmpc_bench_rate_v1(long n, double a, double b)
{
    NMPC_BENCH_CHAINS(double, 1.0)
    return x0;
}

__attribute__((noinline)) double nmpc_bench_rate_v2(long n, double as, double bs)
{
    const nmpc_bench_v2 a = {as, as}, b = {bs, bs}, one = {1, 1};
    NMPC_BENCH_CHAINS(nmpc_bench_v2, one)
    return x0[0] + x0[1];
}

__attribute__((noinline)) double nmpc_bench_rate_v4(long n, double as, double bs)
{
    const nmpc_bench_v4 a = {as, as, as, as}, b = {bs, bs, bs, bs}, one = {1, 1, 1, 1};
    NMPC_BENCH_CHAINS(nmpc_bench_v4, one)
    return x0[0] + x0[1] + x0[2] + x0[3];
}

/* the widest vector of the build's ISA: 4 with AVX, else 2 (a 4-wide type then runs as two halves) */
int nmpc_bench_rate_widest(void)
{
#ifdef __AVX__
    return 4;
#else
    return 2;
#endif
}

/* the ISA macros the compiler set, for the report */
const char *nmpc_bench_rate_isa(void)
{
#if defined(__AVX512F__)
    return "AVX-512F";
#elif defined(__AVX2__) && defined(__FMA__)
    return "AVX2 + FMA (FMA unused: -ffp-contract=off)";
#elif defined(__AVX__)
    return "AVX";
#elif defined(__SSE2__)
    return "SSE2";
#else
    return "no x86 SIMD";
#endif
}
