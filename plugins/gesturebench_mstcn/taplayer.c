/* gesturebench: one MS-TCN residual layer on time-major fp32 rows, forward and backward,
   each in one call (built and loaded by native.py).

   Rows are (T, C) with C = 16 * nv channels, nv in 1..4. The layer is
       hidden[t] = relu(b + sum_j xp[m + t + s_j] @ W_j^T)
       out[t]    = x[t] + keep[t] * (hidden[t] @ W1^T + b1)      (W1 may be absent)
   where xp is the input zero-padded by m >= max |s_j| rows on either side. A block of RB rows
   keeps its accumulators in vector registers across every tap and the 1x1, so the hidden
   activations are read back from L1 only. Each thread owns a run of rows (forward, input
   gradient) or of frames (weight gradients, one partial sum per thread, added at the end).
   Vectors are GCC's generic vector extension of 16 floats, written for AVX-512 (the register
   blocks assume its 32 vector registers; gb_tap_fast says whether the build has it). */
#include <stdlib.h>
#include <string.h>
#ifdef _OPENMP
#include <omp.h>
#else
static int omp_get_thread_num(void) { return 0; }
static int omp_get_num_threads(void) { return 1; }
#endif

typedef float vf __attribute__((vector_size(64), aligned(4), may_alias));
#define VL 16
/* rows per register block: RB x nv accumulators must fit the vector registers */
#if defined(__AVX512F__)
#define RB 6
#else
#define RB 1
#endif
#define TCHUNK 64

/* 1 where the build has AVX-512, the vector width these blocks are written for; elsewhere
   GCC splits the 64-byte vectors and the layer runs some 40 times slower (measured with
   -mno-avx512f), so native.py does not use it */
int gb_tap_fast(void)
{
#if defined(__AVX512F__)
    return 1;
#else
    return 0;
#endif
}

#define LD(p) (*(const vf *)(p))
#define ST(p, v) (*(vf *)(p) = (v))
/* a store past the caches (a non-temporal store; the address 64-byte aligned), and the fence
   that makes such stores visible to every thread */
#if defined(__AVX512F__)
#include <immintrin.h>
#define STREAM(p, v) _mm512_stream_ps((p), (__m512)(v))
#define STREAM_FENCE() _mm_sfence()
#else
#define STREAM(p, v) ST(p, v)
#define STREAM_FENCE() ((void)0)
#endif
/* x in every lane: one broadcast load (`(vf){0} + x` would add to zero first, which the
   compiler must keep, since 0 + -0 is +0) */
static inline __attribute__((always_inline)) vf bcast(float x)
{
    return (vf){x, x, x, x, x, x, x, x, x, x, x, x, x, x, x, x};
}

/* out[r] = init[r] + sum_j sum_k a[(r + off[j]) * lda + k * step] * b_j[k * ldb + :] for
   `rows` rows: step 1 reads rows of a, step = lda its columns (a transposed product, the
   weight gradients' sum over frames). init is a bias row (ldi = 0), a matrix (ldi = C, out
   itself to accumulate) or NULL (zero). */
static inline __attribute__((always_inline)) void rows_gemm(
    const int rows, const int nv, int kdim, int nj, const long *off, const float *a, long lda,
    long step, const float *const *bj, long ldb, const float *init, long ldi, float *out,
    long ldo)
{
    vf acc[RB][4];
    for (int r = 0; r < rows; r++)
        for (int v = 0; v < nv; v++)
            acc[r][v] = init ? LD(init + r * ldi + v * VL) : (vf){0};
    for (int j = 0; j < nj; j++) {
        const float *aj = a + off[j] * lda, *b = bj[j];
        for (int k = 0; k < kdim; k++) {
            vf w[4];
            for (int v = 0; v < nv; v++) w[v] = LD(b + k * ldb + v * VL);
            for (int r = 0; r < rows; r++) {
                const vf s = bcast(aj[r * lda + k * step]);
                for (int v = 0; v < nv; v++) acc[r][v] += s * w[v];
            }
        }
    }
    for (int r = 0; r < rows; r++)
        for (int v = 0; v < nv; v++) ST(out + r * ldo + v * VL, acc[r][v]);
}

/* F(R, NV) with R = RB or 1 rows and NV = nv vectors as constants, which the compiler
   unrolls into register blocks */
#define DISPATCH_NV(R, F)                                                                 \
    switch (nv) {                                                                         \
    case 1: F(R, 1); break;                                                               \
    case 2: F(R, 2); break;                                                               \
    case 3: F(R, 3); break;                                                               \
    default: F(R, 4); break;                                                              \
    }
#define DISPATCH(rows, F)                                                                 \
    do {                                                                                  \
        if ((rows) == RB) { DISPATCH_NV(RB, F) } else { DISPATCH_NV(1, F) }               \
    } while (0)

/* Dropout's multiplier for a block of rows: a (B, T, C) float tensor, or random bytes whose
   bit n & 7 of byte n >> 3 keeps element n = (b * C + channel) * T + t, the channel-major
   order in which the eager routes draw them (so that every route drops the same elements). */
struct drop {
    const float *keep;      /* (B, T, C) multipliers, or NULL */
    const unsigned char *bits;  /* random bytes, or NULL */
    float scale;            /* the multiplier of a kept element (bits only) */
    long frames;
    int c;
};

/* the multipliers of rows [t, t + rows) of video bi: a pointer into keep, else unpacked into
   buf (RB * C); NULL without dropout */
static const float *keep_block(const struct drop *d, int bi, long t, int rows, float *buf)
{
    const long c = d->c;
    if (d->keep) return d->keep + (bi * d->frames + t) * c;
    if (!d->bits) return NULL;
    unsigned window[4 * VL];  /* channel o's bits for rows t.. in its low bits */
    for (int o = 0; o < c; o++) {
        const long n = (bi * c + o) * d->frames + t;
        unsigned w = d->bits[n >> 3];
        if ((n & 7) + rows > 8) w |= (unsigned)d->bits[(n >> 3) + 1] << 8;
        window[o] = w >> (n & 7);
    }
    /* arithmetic, not a branch: the bits are random, so a branch would mispredict half the
       time (that cost 0.5 ms a layer) */
    for (int r = 0; r < rows; r++)
        for (int o = 0; o < c; o++) buf[r * c + o] = (float)((window[o] >> r) & 1u) * d->scale;
    return buf;
}

/* rows [t0, t1) of video bi: the layer's forward */
static void forward_rows(int nv, int nj, const long *off, const float *xp, const float *const *wt,
                         const float *b, const float *w1t, const float *b1,
                         const struct drop *d, int bi, float *hid, float *out, long m,
                         long t0, long t1)
{
    const long c = nv * VL;
    float kbuf[RB * 4 * VL];
    float hbuf[RB * 4 * VL] __attribute__((aligned(64)));
    /* the ReLU output is read again only by the backward, so it is stored past the caches,
       which keep the rows the next layer reads (a fit's forward 1.15x faster at 1 thread;
       BENCHMARKS.md). Rows of 16 * nv floats keep an aligned start aligned. */
    const int stream = !((unsigned long)hid & 63);
    for (long t = t0; t < t1;) {
        const int rows = (t1 - t >= RB) ? RB : 1;
        const float *xt = xp + t * c;
        float *ht = hid + t * c, *ot = out + t * c;
        float *hb = stream ? hbuf : ht;
#define FWD(R, NV) rows_gemm(R, NV, c, nj, off, xt, c, 1, wt, c, b, 0, hb, c)
        DISPATCH(rows, FWD);
#undef FWD
        for (long i = 0; i < rows * c; i++) hb[i] = hb[i] > 0.f ? hb[i] : 0.f;
        if (stream)
            for (long i = 0; i < rows * c; i += VL) STREAM(ht + i, LD(hb + i));
        const float *src = hb;
        if (w1t) {
            const long zero = 0;
#define PW(R, NV) rows_gemm(R, NV, c, 1, &zero, hb, c, 1, &w1t, c, b1, 0, ot, c)
            DISPATCH(rows, PW);
#undef PW
            src = ot;
        }
        const float *xr = xt + m * c;
        const float *kt = keep_block(d, bi, t, rows, kbuf);
        if (kt) {
            for (long i = 0; i < rows * c; i++) ot[i] = xr[i] + kt[i] * src[i];
        } else {
            for (long i = 0; i < rows * c; i++) ot[i] = xr[i] + src[i];
        }
        t += rows;
    }
    if (stream) STREAM_FENCE();
}

static void split(long n, int tid, int nth, long *lo, long *hi)
{
    long per = (n + nth - 1) / nth;
    per = (per + RB - 1) / RB * RB;
    *lo = tid * per < n ? tid * per : n;
    *hi = *lo + per < n ? *lo + per : n;
}

static void transpose(const float *src, long rows, long cols, long lds, float *dst)
{
    for (long i = 0; i < rows; i++)
        for (long j = 0; j < cols; j++) dst[j * rows + i] = src[i * lds + j];
}

/* x: (B, T, C) input, copied into xp (B, T + 2m, C) with m zero rows either side, which the
   backward reads (for one video x may already be xp + m * C, written there by the layer
   before); taps: (C, nj * C) [W_0 | W_1 | ...]; w1: (C, C) or NULL; dropout by keep
   (B, T, C) or by bits (see struct drop), or neither; writes hid (B, T, C) after the ReLU and
   out (B, T, C). */
int gb_tap_forward(int batch, long frames, int c, int nj, const long *shifts, long m,
                   const float *x, float *xp, const float *taps, const float *b,
                   const float *w1, const float *b1, const float *keep, const unsigned char *bits,
                   float scale, float *hid, float *out, int nth)
{
    if (c % VL || c > 4 * VL || nj > 8) return 1;
    const int nv = c / VL;
    float *scratch = malloc(sizeof(float) * (size_t)c * c * (nj + 1));
    if (!scratch) return 2;
    /* a tap whose shift is as long as the video reads only zero padding: left out */
    const float *wt[8];
    long off[8];
    int na = 0;
    for (int j = 0; j < nj; j++) {
        if (labs(shifts[j]) >= frames) continue;
        if (labs(shifts[j]) > m) { free(scratch); return 3; }
        transpose(taps + j * c, c, c, (long)nj * c, scratch + (long)na * c * c);
        wt[na] = scratch + (long)na * c * c;
        off[na++] = m + shifts[j];
    }
    float *w1t = NULL;
    if (w1) { w1t = scratch + (long)nj * c * c; transpose(w1, c, c, c, w1t); }
    const struct drop d = {keep, bits, scale, frames, c};
    const long rows_in = (frames + 2 * m) * c, rows_out = frames * c;
#pragma omp parallel num_threads(nth)
    {
        const int tid = omp_get_thread_num(), nt = omp_get_num_threads();
        long lo, hi;
        split(frames, tid, nt, &lo, &hi);
        for (int bi = 0; bi < batch; bi++) {
            float *xb = xp + bi * rows_in;
            if (tid == 0) memset(xb, 0, sizeof(float) * m * c);
            if (tid == nt - 1) memset(xb + (m + frames) * c, 0, sizeof(float) * m * c);
            if (x + bi * rows_out != xb + m * c)  /* else x is xp's middle rows already */
                memcpy(xb + (m + lo) * c, x + bi * rows_out + lo * c, sizeof(float) * (hi - lo) * c);
        }
#pragma omp barrier
        for (int bi = 0; bi < batch; bi++)
            forward_rows(nv, na, off, xp + bi * rows_in, wt, b, w1t, b1, &d, bi,
                         hid + bi * rows_out, out + bi * rows_out, m, lo, hi);
    }
    free(scratch);
    return 0;
}

/* The backward of gb_tap_forward for the upstream gradient g (B, T, C), with the same
   dropout arguments. gpad (B, T + 2m, C) is work space (the ReLU's gradient, zero-padded);
   writes gx (B, T, C), gtaps (C, nj * C), gb (C), gw1 (C, C) and gb1 (C) (the last two only
   with w1). Each thread takes its frames in chunks of TCHUNK: the ReLU's gradient of a chunk,
   then the chunk's share of every weight gradient while its rows are in L1; after a barrier
   (the taps read other threads' rows), the input gradient of its rows. */
int gb_tap_backward(int batch, long frames, int c, int nj, const long *shifts, long m,
                    const float *xp, const float *taps, const float *hid, const float *w1,
                    const float *keep, const unsigned char *bits, float scale, const float *g,
                    float *gpad, float *gx, float *gtaps, float *gb, float *gw1, float *gb1,
                    int nth)
{
    if (c % VL || c > 4 * VL || nj > 8) return 1;
    const int nv = c / VL;
    const long cc = (long)c * c, rows_in = (frames + 2 * m) * c, rows_out = frames * c;
    const long part = cc * (nj + 1) + 2 * c;  /* one thread's gtaps, gw1, gb, gb1 */
    float *parts = calloc((size_t)part * nth, sizeof(float));
    if (!parts) return 2;
    const float *wj[8];
    long off_in[8], zero = 0;
    int act[8], na = 0;
    for (int j = 0; j < nj; j++) {
        if (labs(shifts[j]) >= frames) continue;  /* as in the forward: its gradient is 0 */
        if (labs(shifts[j]) > m) { free(parts); return 3; }
        act[na] = j;
        wj[na] = taps + j * c;
        off_in[na++] = m - shifts[j];
    }
    int used = 1;
    const struct drop d = {keep, bits, scale, frames, c};
#pragma omp parallel num_threads(nth)
    {
        float kbuf[RB * 4 * VL], go_loc[TCHUNK * 4 * VL];
        const int tid = omp_get_thread_num(), nt = omp_get_num_threads();
#pragma omp single
        used = nt;
        long lo, hi;
        split(frames, tid, nt, &lo, &hi);
        float *mine = parts + tid * part;
        float *p_taps = mine, *p_w1 = mine + cc * nj, *p_b = mine + cc * (nj + 1), *p_b1 = p_b + c;
        for (int bi = 0; bi < batch; bi++) {
            const float *gi = g + bi * rows_out, *hb = hid + bi * rows_out;
            const float *xb = xp + bi * rows_in;
            float *gp = gpad + bi * rows_in;
            if (tid == 0) memset(gp, 0, sizeof(float) * m * c);
            if (tid == nt - 1) memset(gp + (m + frames) * c, 0, sizeof(float) * m * c);
            for (long t = lo; t < hi; t += TCHUNK) {
                const int n = hi - t < TCHUNK ? (int)(hi - t) : TCHUNK;
                /* the 1x1's upstream gradient, g * keep, for the chunk's rows */
                const float *go = gi + t * c;
                if (d.keep || d.bits) {
                    for (int r = 0; r < n; r += RB) {
                        const int rows = n - r >= RB ? RB : n - r;
                        const float *kt = keep_block(&d, bi, t + r, rows, kbuf);
                        for (long i = 0; i < rows * c; i++) go_loc[r * c + i] = go[r * c + i] * kt[i];
                    }
                    go = go_loc;
                }
                /* the ReLU's gradient, into the zero-padded rows the input gradient reads */
                float *dh = gp + (m + t) * c;
                if (w1) {
                    for (int r = 0; r < n;) {
                        const int rows = n - r >= RB ? RB : 1;
#define GH(R, NV) rows_gemm(R, NV, c, 1, &zero, go + r * c, c, 1, &w1, c, NULL, 0, dh + r * c, c)
                        DISPATCH(rows, GH);
#undef GH
                        r += rows;
                    }
                } else {
                    memcpy(dh, go, sizeof(float) * n * c);
                }
                const float *h = hb + t * c;
                for (long i = 0; i < n * c; i++) if (!(h[i] > 0.f)) dh[i] = 0.f;
                /* the chunk's share of the weight gradients */
                for (int r = 0; r < n; r++)
                    for (int o = 0; o < c; o++) p_b[o] += dh[r * c + o];
                for (int a = 0; a < na; a++) {
                    const int j = act[a];
                    const float *xs = xb + (m + t + shifts[j]) * c;
                    for (int o = 0; o < c;) {
                        const int rows = c - o >= RB ? RB : 1;
                        float *g_tap = p_taps + o * nj * c + j * c;
#define WG(R, NV) rows_gemm(R, NV, n, 1, &zero, dh + o, 1, c, &xs, c, g_tap, (long)nj * c, g_tap, (long)nj * c)
                        DISPATCH(rows, WG);
#undef WG
                        o += rows;
                    }
                }
                if (w1) {
                    for (int r = 0; r < n; r++)
                        for (int o = 0; o < c; o++) p_b1[o] += go[r * c + o];
                    for (int o = 0; o < c;) {
                        const int rows = c - o >= RB ? RB : 1;
#define W1G(R, NV) rows_gemm(R, NV, n, 1, &zero, go + o, 1, c, &h, c, p_w1 + o * c, c, p_w1 + o * c, c)
                        DISPATCH(rows, W1G);
#undef W1G
                        o += rows;
                    }
                }
            }
        }
#pragma omp barrier
        /* input gradient: gx[u] = g[u] + sum_j dh[u - s_j] @ W_j */
        for (int bi = 0; bi < batch; bi++) {
            const float *gp = gpad + bi * rows_in;
            for (long t = lo; t < hi;) {
                const int rows = hi - t >= RB ? RB : 1;
                const float *gu = g + bi * rows_out + t * c;
                float *out = gx + bi * rows_out + t * c;
#define GX(R, NV) rows_gemm(R, NV, c, na, off_in, gp + t * c, c, 1, wj, (long)nj * c, gu, c, out, c)
                DISPATCH(rows, GX);
#undef GX
                t += rows;
            }
        }
    }
    memcpy(gtaps, parts, sizeof(float) * cc * nj);
    memcpy(gb, parts + cc * (nj + 1), sizeof(float) * c);
    if (w1) { memcpy(gw1, parts + cc * nj, sizeof(float) * cc); memcpy(gb1, parts + cc * (nj + 1) + c, sizeof(float) * c); }
    for (int p = 1; p < used; p++) {
        const float *q = parts + p * part;
        for (long i = 0; i < cc * nj; i++) gtaps[i] += q[i];
        for (int i = 0; i < c; i++) gb[i] += q[cc * (nj + 1) + i];
        if (w1) {
            for (long i = 0; i < cc; i++) gw1[i] += q[cc * nj + i];
            for (int i = 0; i < c; i++) gb1[i] += q[cc * (nj + 1) + c + i];
        }
    }
    free(parts);
    return 0;
}

/* ---- a stage: consecutive layers of one video ------------------------------------------ */

/* One layer of a stage as gb_stage_forward and gb_stage_backward take it (every field 8 bytes,
   so native.py's ctypes mirror has no padding to agree on): its taps and 1x1 as
   gb_tap_forward takes them, its dropout, its padded input rows xp (T + 2m, C) and ReLU output
   hid (T, C), which the forward writes and the backward reads, and the gradients the backward
   writes (gw1, gb1 only with w1). */
struct gb_layer {
    long nj, m;
    long shifts[8];
    const float *taps, *b, *w1, *b1, *keep;
    const unsigned char *bits;
    double scale;
    float *xp, *hid, *gtaps, *gb, *gw1, *gb1;
};

/* the n layers in turn on one video's rows x (T, C): layer i writes its output into the middle
   rows of layer i + 1's xp (which then copies nothing), the last into out */
int gb_stage_forward(int n, long frames, int c, const struct gb_layer *layers, const float *x,
                     float *out, int nth)
{
    for (int i = 0; i < n; i++) {
        const struct gb_layer *l = layers + i;
        const float *in = i ? l->xp + l->m * c : x;
        float *o = i + 1 < n ? layers[i + 1].xp + layers[i + 1].m * c : out;
        const int code = gb_tap_forward(1, frames, c, (int)l->nj, l->shifts, l->m, in, l->xp,
                                        l->taps, l->b, l->w1, l->b1, l->keep, l->bits,
                                        (float)l->scale, l->hid, o, nth);
        if (code) return code;
    }
    return 0;
}

/* the backward of gb_stage_forward for the upstream gradient g (T, C): layer i's input
   gradient goes to buf0 for even i and buf1 for odd i (so the stage's is in buf0); work holds
   (T + 2m, C) for the widest margin */
int gb_stage_backward(int n, long frames, int c, const struct gb_layer *layers, const float *g,
                      float *work, float *buf0, float *buf1, int nth)
{
    const float *gi = g;
    for (int i = n - 1; i >= 0; i--) {
        const struct gb_layer *l = layers + i;
        float *gx = i % 2 ? buf1 : buf0;
        const int code = gb_tap_backward(1, frames, c, (int)l->nj, l->shifts, l->m, l->xp,
                                         l->taps, l->hid, l->w1, l->keep, l->bits,
                                         (float)l->scale, gi, work, gx, l->gtaps, l->gb,
                                         l->gw1, l->gb1, nth);
        if (code) return code;
        gi = gx;
    }
    return 0;
}

/* ---- the dual-dilated layer's fold ----------------------------------------------------- */

/* out (m, n) = a (m, k) @ b (k, n) (+ out where acc), for n a multiple of VL */
static void small_gemm(long m, long n, long k, const float *a, long lda, const float *b,
                       long ldb, float *out, long ldo, int acc)
{
    const long zero = 0;
    for (long q = 0; q < n; q += 4 * VL) {
        const int nv = (int)((n - q < 4 * VL ? n - q : 4 * VL) / VL);
        const float *bq = b + q;
        for (long r = 0; r < m;) {
            const int rows = m - r >= RB ? RB : 1;
            const float *init = acc ? out + r * ldo + q : NULL;
#define SG(R, NV) rows_gemm(R, NV, k, 1, &zero, a + r * lda, lda, 1, &bq, ldb, init, ldo, out + r * ldo + q, ldo)
            DISPATCH(rows, SG);
#undef SG
            r += rows;
        }
    }
}

/* the input-side block that tap k of branch br (0: a, 1: b) lands in: -a, 0, a, -b, b with
   the centres summed, or three blocks when the two dilations are equal */
static int fold_block(int same, int br, int k)
{
    static const int order[2][3] = {{0, 1, 2}, {3, 1, 4}};
    return same ? k : order[br][k];
}

/* taps (C, J * C), J = 3 if same else 5, and bias (C) of fuse(cat(conv_a(x), conv_b(x))):
   fuse (C, 2C) = [F_a | F_b], w_a and w_b (C, C, 3) conv weights. */
int gb_dual_fold(int c, int same, const float *fuse, const float *fuse_b, const float *wa,
                 const float *ba, const float *wb, const float *bb, float *taps, float *bias)
{
    if (c % VL) return 1;
    const int nj = same ? 3 : 5;
    float *t = malloc(sizeof(float) * (size_t)c * 3 * c);
    if (!t) return 2;
    memset(taps, 0, sizeof(float) * (size_t)c * nj * c);
    for (int br = 0; br < 2; br++) {
        small_gemm(c, 3L * c, c, fuse + br * c, 2L * c, br ? wb : wa, 3L * c, t, 3L * c, 0);
        for (long o = 0; o < c; o++)
            for (int k = 0; k < 3; k++) {
                float *dst = taps + o * nj * c + (long)fold_block(same, br, k) * c;
                for (long i = 0; i < c; i++) dst[i] += t[o * 3 * c + i * 3 + k];
            }
    }
    for (long o = 0; o < c; o++) {
        float s = fuse_b[o];
        for (long m = 0; m < c; m++) s += fuse[o * 2 * c + m] * ba[m] + fuse[o * 2 * c + c + m] * bb[m];
        bias[o] = s;
    }
    free(t);
    return 0;
}

/* gb_dual_fold's backward for g_taps (C, J * C) and g_bias (C): writes g_fuse (C, 2C),
   g_wa, g_wb (C, C, 3), g_ba, g_bb (C); the fuse bias's gradient is g_bias itself. */
int gb_dual_fold_backward(int c, int same, const float *fuse, const float *wa, const float *ba,
                          const float *wb, const float *bb, const float *g_taps,
                          const float *g_bias, float *g_fuse, float *g_wa, float *g_ba,
                          float *g_wb, float *g_bb)
{
    if (c % VL) return 1;
    const int nj = same ? 3 : 5;
    const long c3 = 3L * c;
    float *gt = malloc(sizeof(float) * (size_t)c * c3 * 2 + sizeof(float) * (size_t)c * c);
    if (!gt) return 2;
    float *wt = gt + c * c3, *ft = wt + c3 * c;
    for (int br = 0; br < 2; br++) {
        const float *w = br ? wb : wa, *b = br ? bb : ba, *f = fuse + br * c;
        float *gw = br ? g_wb : g_wa, *gb = br ? g_bb : g_ba;
        /* this branch's tap gradients in the conv weight's order (o, i, k) */
        for (long o = 0; o < c; o++)
            for (int k = 0; k < 3; k++) {
                const float *src = g_taps + o * nj * c + (long)fold_block(same, br, k) * c;
                for (long i = 0; i < c; i++) gt[o * c3 + i * 3 + k] = src[i];
            }
        /* dF = g_t @ w^T + g_bias b^T */
        transpose(w, c, c3, c3, wt);  /* (3C, C) */
        small_gemm(c, c, c3, gt, c3, wt, c, g_fuse + br * c, 2L * c, 0);
        for (long o = 0; o < c; o++)
            for (long m = 0; m < c; m++) g_fuse[o * 2 * c + br * c + m] += g_bias[o] * b[m];
        /* dW = F^T @ g_t, db = F^T @ g_bias */
        transpose(f, c, c, 2L * c, ft);  /* (C, C) */
        small_gemm(c, c3, c, ft, c, gt, c3, gw, c3, 0);
        for (long m = 0; m < c; m++) {
            float s = 0.f;
            for (long o = 0; o < c; o++) s += ft[m * c + o] * g_bias[o];
            gb[m] = s;
        }
    }
    free(gt);
    return 0;
}
