/* CHOLMOD's supernodal LL^T on a matrix exported by
 * `benches/solve.rs --m M --export-matrix PATH` (a measurement for
 * docs/benchmarks-solve.md, "Other sparse Cholesky codes on the same
 * matrix"; driven by scripts/bench_cholmod.sh; CHOLMOD is not a dependency
 * of pfem).
 *
 *   gcc -O2 -o cholmod_factor scripts/cholmod_factor.c -lcholmod -lsuitesparseconfig -ldl -lm
 *   OPENBLAS_NUM_THREADS=1 ./cholmod_factor MATRIX RUNS [ORDERING...] [--perm-out PREFIX]
 *
 * MATRIX: the lower triangle of the symmetric matrix in CSC, little endian:
 * n, nnz (u64), column pointers (n+1 i64), row indices (nnz i64, sorted in
 * each column), values (nnz f64).  ORDERING: amd, metis, nesdis (default:
 * amd metis).  For each ordering: cholmod_l_analyze (forced supernodal,
 * that one ordering, CHOLMOD's default postordering and relaxed
 * amalgamation), one warm-up cholmod_l_factorize, then RUNS timed numeric
 * refactorisations of the same factor object, interleaved across the
 * orderings (run r of every ordering before run r+1 of any); then one timed
 * cholmod_l_solve of K x = b, b = 1, and the residual ||K x - b|| / ||b||
 * (cholmod_l_sdmult with the symmetric lower matrix).  With --perm-out the
 * final fill-reducing permutation L->Perm (perm[new] = old, n i64) of each
 * ordering is written to PREFIX.ORDERING.perm, so faer can factor with the
 * same ordering (benches/solve.rs --factor-matrix ... --perm NAME=FILE).
 *
 * Prints one line per ordering:
 *   cholmod ordering=... blas_threads=... n=... fact=<median s> fact_min=... cpu=<median s>
 *   analyze=... solve=... lnz=... xsize=... flops=... supernodes=... resid=...
 * cpu = the calling thread's CPU time per factorisation (meaningful with 1
 * BLAS thread: the time the machine's load did not take).
 * lnz = nnz(L) from the symbolic analysis, xsize = stored entries of the
 * supernodal factor (comparable to faer's len_val), flops = CHOLMOD's count
 * for the factorisation (Common->fl). */
#include <dlfcn.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <suitesparse/cholmod.h>
#include <time.h>

#define MAXORD 8

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

/* CPU time of the calling thread, read as benches/solve.rs reads it
 * (/proc/thread-self/schedstat, ns on the CPU); NaN where unavailable. */
static double thread_cpu(void) {
    FILE *f = fopen("/proc/thread-self/schedstat", "r");
    double ns = 0;
    if (!f) return 0.0 / 0.0;
    int ok = fscanf(f, "%lf", &ns) == 1;
    fclose(f);
    return ok ? 1e-9 * ns : 0.0 / 0.0;
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *v, int n) {
    qsort(v, n, sizeof *v, cmp_double);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

static void read_exact(FILE *f, void *p, size_t size, size_t n, const char *path) {
    if (fread(p, size, n, f) != n) {
        fprintf(stderr, "%s: truncated\n", path);
        exit(1);
    }
}

static int blas_threads(void) {
    int (*get)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "openblas_get_num_threads");
    return get ? get() : -1;
}

int main(int argc, char **argv) {
    if (argc < 3) {
        fprintf(stderr, "usage: %s MATRIX RUNS [amd|metis|nesdis ...] [--perm-out PREFIX]\n", argv[0]);
        return 2;
    }
    const char *path = argv[1];
    int runs = atoi(argv[2]);
    const char *names[MAXORD];
    int methods[MAXORD], nord = 0;
    const char *perm_out = NULL;
    for (int i = 3; i < argc; i++) {
        if (!strcmp(argv[i], "--perm-out") && i + 1 < argc) {
            perm_out = argv[++i];
            continue;
        }
        int m = !strcmp(argv[i], "amd")      ? CHOLMOD_AMD
                : !strcmp(argv[i], "metis")  ? CHOLMOD_METIS
                : !strcmp(argv[i], "nesdis") ? CHOLMOD_NESDIS
                                             : -1;
        if (m < 0 || nord == MAXORD) {
            fprintf(stderr, "unknown ordering %s\n", argv[i]);
            return 2;
        }
        names[nord] = argv[i];
        methods[nord++] = m;
    }
    if (nord == 0) {
        names[0] = "amd", methods[0] = CHOLMOD_AMD;
        names[1] = "metis", methods[1] = CHOLMOD_METIS;
        nord = 2;
    }

    cholmod_common c;
    cholmod_l_start(&c);
    c.supernodal = CHOLMOD_SUPERNODAL;

    FILE *f = fopen(path, "rb");
    if (!f) {
        perror(path);
        return 1;
    }
    uint64_t hdr[2];
    read_exact(f, hdr, 8, 2, path);
    size_t n = hdr[0], nnz = hdr[1];
    cholmod_sparse *A = cholmod_l_allocate_sparse(n, n, nnz, 1, 1, -1, CHOLMOD_REAL, &c);
    read_exact(f, A->p, 8, n + 1, path);
    read_exact(f, A->i, 8, nnz, path);
    read_exact(f, A->x, 8, nnz, path);
    fclose(f);
    if (!cholmod_l_check_sparse(A, &c)) {
        fprintf(stderr, "%s: not a valid CSC matrix\n", path);
        return 1;
    }

    cholmod_factor *L[MAXORD];
    double t_an[MAXORD], lnz[MAXORD], fl[MAXORD];
    double *times = malloc(sizeof(double) * nord * (runs > 0 ? runs : 1));
    double *cpus = malloc(sizeof(double) * nord * (runs > 0 ? runs : 1));
    for (int k = 0; k < nord; k++) {
        c.nmethods = 1;
        c.method[0].ordering = methods[k];
        c.postorder = 1;
        double t0 = now();
        L[k] = cholmod_l_analyze(A, &c);
        t_an[k] = now() - t0;
        if (!L[k] || c.status != CHOLMOD_OK) {
            fprintf(stderr, "analyze (%s) failed: status %d\n", names[k], c.status);
            return 1;
        }
        lnz[k] = c.lnz;
        fl[k] = c.fl;
        /* warm-up: allocates and first touches the factor's values */
        if (!cholmod_l_factorize(A, L[k], &c) || c.status != CHOLMOD_OK) {
            fprintf(stderr, "factorize (%s) failed: status %d\n", names[k], c.status);
            return 1;
        }
    }
    for (int r = 0; r < runs; r++) {
        for (int k = 0; k < nord; k++) {
            double c0 = thread_cpu(), t0 = now();
            cholmod_l_factorize(A, L[k], &c);
            times[k * runs + r] = now() - t0;
            cpus[k * runs + r] = thread_cpu() - c0;
            if (c.status != CHOLMOD_OK) {
                fprintf(stderr, "factorize (%s) failed: status %d\n", names[k], c.status);
                return 1;
            }
        }
    }
    cholmod_dense *b = cholmod_l_ones(n, 1, CHOLMOD_REAL, &c);
    double one[2] = {1, 0}, minus_one[2] = {-1, 0};
    for (int k = 0; k < nord; k++) {
        double t0 = now();
        cholmod_dense *x = cholmod_l_solve(CHOLMOD_A, L[k], b, &c);
        double t_solve = now() - t0;
        cholmod_dense *res = cholmod_l_copy_dense(b, &c);
        /* res = b - A x */
        cholmod_l_sdmult(A, 0, minus_one, one, x, res, &c);
        double resid = cholmod_l_norm_dense(res, 2, &c) / cholmod_l_norm_dense(b, 2, &c);
        double tmin = times[k * runs];
        for (int r = 1; r < runs; r++)
            if (times[k * runs + r] < tmin) tmin = times[k * runs + r];
        double fact = median(times + k * runs, runs);
        double cpu = median(cpus + k * runs, runs);
        printf("cholmod ordering=%s blas_threads=%d n=%zu nnzA_lower=%zu runs=%d fact=%.6f fact_min=%.6f cpu=%.6f analyze=%.6f "
               "solve=%.6f lnz=%.0f xsize=%zu flops=%.4e supernodes=%zu is_super=%d is_ll=%d resid=%.3e\n",
               names[k], blas_threads(), n, nnz, runs, fact, tmin, cpu, t_an[k], t_solve, lnz[k], L[k]->xsize, fl[k],
               L[k]->nsuper, L[k]->is_super, L[k]->is_ll, resid);
        if (perm_out) {
            char file[4096];
            snprintf(file, sizeof file, "%s.%s.perm", perm_out, names[k]);
            FILE *pf = fopen(file, "wb");
            if (!pf || fwrite(L[k]->Perm, 8, n, pf) != n) {
                perror(file);
                return 1;
            }
            fclose(pf);
        }
        cholmod_l_free_dense(&x, &c);
        cholmod_l_free_dense(&res, &c);
    }
    cholmod_l_free_dense(&b, &c);
    for (int k = 0; k < nord; k++) cholmod_l_free_factor(&L[k], &c);
    cholmod_l_free_sparse(&A, &c);
    cholmod_l_finish(&c);
    free(times);
    free(cpus);
    return 0;
}
