/*
 * The waypoint solver's three hot loops, compiled: candidate masks from exact
 * spheres, the refit-and-recount loop, and batched algebraic (Kåsa) waypoints.
 *
 * Why C: a solve is a few hundred small numpy calls (about 0.8 ms warm, 2.5-3.3 ms in
 * a busy swarm), and every drone solves at the same moment on shared cores. The same
 * arithmetic here costs tens of microseconds. swarmd/core/search_kernels.py is the
 * only caller; it holds the numpy version of each kernel as the fallback and as the
 * reference the tests compare these against.
 *
 * Inputs are C-contiguous buffers: points (m x d float64), subset indices (k x (d+1)
 * intp), masks (k x m bytes, 0 or 1). d is 2 or 3. Nothing here keeps state, and the
 * arithmetic runs without the GIL so the Zenoh callbacks can keep enqueueing.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define MAX_DIM 3
#define MAX_COLS (MAX_DIM + 1)
/* Mirrors of swarmd/core/spheres.py: keep the two in step. */
#define DEGENERACY_RATIO 1e-9
#define GAUSS_NEWTON_STEPS 25
#define GAUSS_NEWTON_STOP 1e-9
#define KASA_MIN_DET 1e-12

/* ---- small dense linear algebra ------------------------------------------------ */

/* Least squares min |A x - b| for a tall rows x cols system (cols <= MAX_COLS) by
 * Householder QR. `a` (row-major) and `b` are overwritten. Returns 0, or -1 when A is
 * rank-deficient: some |R_jj| at or below eps * max(rows, cols) * max |R_ii|, the
 * cut-off numpy's lstsq applies to singular values. */
static int lstsq_qr(double *a, double *b, Py_ssize_t rows, int cols, double *x)
{
    double diag[MAX_COLS];
    double largest = 0.0;
    if (rows < cols)
        return -1;
    for (int j = 0; j < cols; j++) {
        double norm_sq = 0.0;
        for (Py_ssize_t i = j; i < rows; i++)
            norm_sq += a[i * cols + j] * a[i * cols + j];
        double norm = sqrt(norm_sq);
        if (norm == 0.0) {
            diag[j] = 0.0;
            continue;
        }
        double head = a[j * cols + j];
        double alpha = head > 0 ? -norm : norm;
        /* v = column j below the diagonal with v_0 = head - alpha; |v|^2 below. */
        double v_sq = norm_sq - head * head + (head - alpha) * (head - alpha);
        a[j * cols + j] = head - alpha;
        for (int c = j + 1; c < cols; c++) {
            double dot = 0.0;
            for (Py_ssize_t i = j; i < rows; i++)
                dot += a[i * cols + j] * a[i * cols + c];
            double f = 2.0 * dot / v_sq;
            for (Py_ssize_t i = j; i < rows; i++)
                a[i * cols + c] -= f * a[i * cols + j];
        }
        double dot = 0.0;
        for (Py_ssize_t i = j; i < rows; i++)
            dot += a[i * cols + j] * b[i];
        double f = 2.0 * dot / v_sq;
        for (Py_ssize_t i = j; i < rows; i++)
            b[i] -= f * a[i * cols + j];
        diag[j] = alpha;
        if (fabs(alpha) > largest)
            largest = fabs(alpha);
    }
    double cutoff = DBL_EPSILON * (double)(rows > cols ? rows : cols) * largest;
    for (int j = 0; j < cols; j++)
        if (!(fabs(diag[j]) > cutoff))
            return -1;
    for (int j = cols - 1; j >= 0; j--) {
        double s = b[j];
        for (int c = j + 1; c < cols; c++)
            s -= a[j * cols + c] * x[c];
        x[j] = s / diag[j];
    }
    return 0;
}

/* Solve the square system n x n (n <= MAX_COLS) by elimination with partial pivoting.
 * `a` and `b` are overwritten. Returns |det A|. */
static double solve_square(double *a, double *b, int n, double *x)
{
    double det = 1.0;
    for (int j = 0; j < n; j++) {
        int pivot = j;
        for (int i = j + 1; i < n; i++)
            if (fabs(a[i * n + j]) > fabs(a[pivot * n + j]))
                pivot = i;
        if (pivot != j) {
            for (int c = 0; c < n; c++) {
                double t = a[j * n + c];
                a[j * n + c] = a[pivot * n + c];
                a[pivot * n + c] = t;
            }
            double t = b[j];
            b[j] = b[pivot];
            b[pivot] = t;
        }
        double p = a[j * n + j];
        det *= p;
        if (p == 0.0)
            return 0.0;
        for (int i = j + 1; i < n; i++) {
            double f = a[i * n + j] / p;
            for (int c = j; c < n; c++)
                a[i * n + c] -= f * a[j * n + c];
            b[i] -= f * b[j];
        }
    }
    for (int j = n - 1; j >= 0; j--) {
        double s = b[j];
        for (int c = j + 1; c < n; c++)
            s -= a[j * n + c] * x[c];
        x[j] = s / a[j * n + j];
    }
    return fabs(det);
}

/* Mean of the points and the largest coordinate deviation from it (1 when all agree):
 * the normalisation both Kåsa fits use. */
static void centring(const double *pts, Py_ssize_t m, int d, double *mean, double *scale)
{
    for (int c = 0; c < d; c++) {
        double s = 0.0;
        for (Py_ssize_t i = 0; i < m; i++)
            s += pts[i * d + c];
        mean[c] = s / (double)m;
    }
    double largest = 0.0;
    for (Py_ssize_t i = 0; i < m; i++)
        for (int c = 0; c < d; c++) {
            double dev = fabs(pts[i * d + c] - mean[c]);
            if (dev > largest)
                largest = dev;
        }
    *scale = largest > 0.0 ? largest : 1.0;
}

/* The Kåsa system of m points: rows [2 l, 1] and targets |l|^2 for the centred, scaled
 * points l = (p - mean) / scale. `design` holds m * (d + 1) doubles, `target` m. */
static void kasa_design(const double *pts, Py_ssize_t m, int d, double *mean, double *scale,
                        double *design, double *target)
{
    int cols = d + 1;
    centring(pts, m, d, mean, scale);
    for (Py_ssize_t i = 0; i < m; i++) {
        double sq = 0.0;
        for (int c = 0; c < d; c++) {
            double local = (pts[i * d + c] - mean[c]) / *scale;
            design[i * cols + c] = 2.0 * local;
            sq += local * local;
        }
        design[i * cols + d] = 1.0;
        target[i] = sq;
    }
}

/* ---- sphere fits ---------------------------------------------------------------- */

/* Kåsa fit of `m` points (packed m x d): least squares on |p|^2 = 2 p.c + k in centred,
 * scaled coordinates. `work` holds m * (d + 2) doubles. Returns 0, or -1 when the
 * points are degenerate (rank-deficient design) or give no real radius. */
static int fit_algebraic(const double *pts, Py_ssize_t m, int d, double *work,
                         double *centre, double *radius)
{
    int cols = d + 1;
    double mean[MAX_DIM], scale, sol[MAX_COLS];
    double *design = work, *target = work + m * cols;
    kasa_design(pts, m, d, mean, &scale, design, target);
    if (lstsq_qr(design, target, m, cols, sol) != 0)
        return -1;
    double radius_sq = sol[d];
    for (int c = 0; c < d; c++)
        radius_sq += sol[c] * sol[c];
    if (!(radius_sq > 0.0))
        return -1;
    for (int c = 0; c < d; c++)
        centre[c] = mean[c] + scale * sol[c];
    *radius = scale * sqrt(radius_sq);
    return 0;
}

/* Gauss-Newton on |p - c| - r from (centre, radius), in place. `work` holds
 * m * (d + 2) doubles. Returns 0, or -1 if the result is not finite. */
static int refit_geometric(const double *pts, Py_ssize_t m, int d, double *work,
                           double *centre, double *radius)
{
    int cols = d + 1;
    double c[MAX_DIM], r = *radius, step[MAX_COLS];
    double *jac = work, *res = work + m * cols;
    memcpy(c, centre, sizeof(double) * d);
    for (int it = 0; it < GAUSS_NEWTON_STEPS; it++) {
        int touching = 0;
        for (Py_ssize_t i = 0; i < m && !touching; i++) {
            double diff[MAX_DIM], dist_sq = 0.0;
            for (int k = 0; k < d; k++) {
                diff[k] = c[k] - pts[i * d + k];
                dist_sq += diff[k] * diff[k];
            }
            double dist = sqrt(dist_sq);
            touching = dist == 0.0;
            for (int k = 0; k < d; k++)
                jac[i * cols + k] = diff[k] / dist;
            jac[i * cols + d] = -1.0;
            res[i] = r - dist;
        }
        /* A report on the centre has no gradient; a degenerate set has no unique
         * step. Either way the fit stops where it is. */
        if (touching || lstsq_qr(jac, res, m, cols, step) != 0)
            break;
        double step_sq = 0.0;
        for (int k = 0; k < d; k++)
            c[k] += step[k];
        r += step[d];
        for (int k = 0; k < cols; k++)
            step_sq += step[k] * step[k];
        if (sqrt(step_sq) < GAUSS_NEWTON_STOP * (fabs(r) > 1.0 ? fabs(r) : 1.0))
            break;
    }
    r = fabs(r);
    for (int k = 0; k < d; k++)
        if (!isfinite(c[k]))
            return -1;
    if (!isfinite(r))
        return -1;
    memcpy(centre, c, sizeof(double) * d);
    *radius = r;
    return 0;
}

/* ---- Python entry points ------------------------------------------------------- */

typedef struct {
    Py_buffer view;
    int held;
} Buffer;

static void release(Buffer *b)
{
    if (b->held)
        PyBuffer_Release(&b->view);
    b->held = 0;
}

static int check_points(Py_ssize_t bytes, int d, Py_ssize_t *m)
{
    if (d != 2 && d != 3) {
        PyErr_Format(PyExc_ValueError, "dim must be 2 or 3, got %d", d);
        return -1;
    }
    if (bytes % (Py_ssize_t)(sizeof(double) * d) != 0) {
        PyErr_SetString(PyExc_ValueError, "points buffer is not a whole number of rows");
        return -1;
    }
    *m = bytes / (Py_ssize_t)(sizeof(double) * d);
    if (*m < 1) {
        PyErr_SetString(PyExc_ValueError, "need at least one point");
        return -1;
    }
    return 0;
}

typedef struct {
    const uint8_t *mask;
    Py_ssize_t count;
    Py_ssize_t width;
} MaskRecord;

/* Best first: more support, then the mask's 0/1 bytes in ascending order, the order
 * numpy.unique puts packed masks in. */
static int by_support_then_bytes(const void *left, const void *right)
{
    const MaskRecord *a = left, *b = right;
    if (a->count != b->count)
        return a->count > b->count ? -1 : 1;
    return memcmp(a->mask, b->mask, (size_t)a->width);
}

PyDoc_STRVAR(candidate_masks_doc,
             "candidate_masks(points, dim, index, tol, threshold, promoted)\n"
             "-> (masks: bytes, best_support: int, any_well_posed: bool)\n\n"
             "Inlier masks (rows of m bytes) of the exact spheres through each subset,\n"
             "distinct and best first, filtered as search_kernels.Kernels.candidate_masks says.");

static PyObject *candidate_masks(PyObject *self, PyObject *args)
{
    Buffer points = {0}, index = {0};
    int d, threshold, promoted;
    double tol;
    Py_ssize_t m, k;
    PyObject *result = NULL;
    uint8_t *masks = NULL;
    MaskRecord *records = NULL;
    (void)self;
    if (!PyArg_ParseTuple(args, "y*iy*dii", &points.view, &d, &index.view, &tol, &threshold,
                          &promoted))
        return NULL;
    points.held = index.held = 1;
    if (check_points(points.view.len, d, &m) != 0)
        goto done;
    if (index.view.len % (Py_ssize_t)(sizeof(Py_ssize_t) * (d + 1)) != 0) {
        PyErr_SetString(PyExc_ValueError, "index buffer is not a whole number of subsets");
        goto done;
    }
    k = index.view.len / (Py_ssize_t)(sizeof(Py_ssize_t) * (d + 1));
    const double *pts = points.view.buf;
    const Py_ssize_t *idx = index.view.buf;
    for (Py_ssize_t i = 0; i < k * (d + 1); i++)
        if (idx[i] < 0 || idx[i] >= m) {
            PyErr_Format(PyExc_IndexError, "subset index %zd out of range for %zd points",
                         idx[i], m);
            goto done;
        }
    masks = PyMem_Malloc((size_t)(k > 0 ? k : 1) * (size_t)m);
    records = PyMem_Malloc(sizeof(MaskRecord) * (size_t)(k > 0 ? k : 1));
    if (masks == NULL || records == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    Py_ssize_t well_posed = 0, kept = 0, best = 0;
    Py_BEGIN_ALLOW_THREADS;
    for (Py_ssize_t s = 0; s < k; s++) {
        const Py_ssize_t *subset = idx + s * (d + 1);
        const double *anchor = pts + subset[0] * d;
        double rel[MAX_DIM][MAX_DIM], half_sq[MAX_DIM], numer[MAX_DIM], det, scale = 1.0;
        for (int i = 0; i < d; i++) {
            double sq = 0.0;
            for (int c = 0; c < d; c++) {
                rel[i][c] = pts[subset[i + 1] * d + c] - anchor[c];
                sq += rel[i][c] * rel[i][c];
            }
            half_sq[i] = 0.5 * sq;
            scale *= sqrt(sq);
        }
        if (d == 2) {
            det = rel[0][0] * rel[1][1] - rel[0][1] * rel[1][0];
            numer[0] = half_sq[0] * rel[1][1] - half_sq[1] * rel[0][1];
            numer[1] = half_sq[1] * rel[0][0] - half_sq[0] * rel[1][0];
        } else {
            /* Cramer's rule: the adjugate's columns are b x c, c x a, a x b. */
            double cross[MAX_DIM][MAX_DIM];
            for (int i = 0; i < 3; i++) {
                const double *u = rel[(i + 1) % 3], *w = rel[(i + 2) % 3];
                cross[i][0] = u[1] * w[2] - u[2] * w[1];
                cross[i][1] = u[2] * w[0] - u[0] * w[2];
                cross[i][2] = u[0] * w[1] - u[1] * w[0];
            }
            det = rel[0][0] * cross[0][0] + rel[0][1] * cross[0][1] + rel[0][2] * cross[0][2];
            for (int c = 0; c < 3; c++)
                numer[c] = half_sq[0] * cross[0][c] + half_sq[1] * cross[1][c] +
                           half_sq[2] * cross[2][c];
        }
        if (!(fabs(det) > DEGENERACY_RATIO * scale))
            continue;
        double centre[MAX_DIM], radius_sq = 0.0;
        int finite = 1;
        for (int c = 0; c < d; c++) {
            double offset = numer[c] / det;
            finite &= isfinite(offset);
            centre[c] = anchor[c] + offset;
            radius_sq += offset * offset;
        }
        if (!finite)
            continue;
        well_posed++;
        double radius = sqrt(radius_sq);
        double inner = radius - tol > 0.0 ? radius - tol : 0.0;
        double inner_sq = inner * inner, outer_sq = (radius + tol) * (radius + tol);
        uint8_t *row = masks + kept * m;
        Py_ssize_t count = 0;
        for (Py_ssize_t j = 0; j < m; j++) {
            double dist_sq = 0.0;
            for (int c = 0; c < d; c++) {
                double delta = pts[j * d + c] - centre[c];
                dist_sq += delta * delta;
            }
            row[j] = dist_sq >= inner_sq && dist_sq <= outer_sq;
            count += row[j];
        }
        records[kept].mask = row;
        records[kept].count = count;
        records[kept].width = m;
        kept++;
    }
    qsort(records, (size_t)kept, sizeof(MaskRecord), by_support_then_bytes);
    /* Equal masks have equal support, so after the sort duplicates are neighbours. */
    Py_ssize_t distinct = 0;
    for (Py_ssize_t r = 0; r < kept; r++)
        if (distinct == 0 || memcmp(records[distinct - 1].mask, records[r].mask, (size_t)m) != 0)
            records[distinct++] = records[r];
    kept = distinct;
    best = kept > 0 ? records[0].count : 0;
    Py_END_ALLOW_THREADS;

    /* Keep every mask that reaches the threshold or, failing any, the best few below
     * it; of those, only masks a refit could grow (more than d + 1 inliers). */
    Py_ssize_t strong = 0;
    while (strong < kept && records[strong].count >= threshold)
        strong++;
    Py_ssize_t keep = strong > promoted ? strong : promoted;
    if (keep > kept)
        keep = kept;
    PyObject *out = PyBytes_FromStringAndSize(NULL, keep * m);
    if (out == NULL)
        goto done;
    char *dst = PyBytes_AS_STRING(out);
    Py_ssize_t rows = 0;
    for (Py_ssize_t r = 0; r < keep; r++)
        if (records[r].count >= threshold || records[r].count > d + 1)
            memcpy(dst + (rows++) * m, records[r].mask, (size_t)m);
    if (_PyBytes_Resize(&out, rows * m) != 0)
        goto done;
    result = Py_BuildValue("NnO", out, best, well_posed > 0 ? Py_True : Py_False);
done:
    PyMem_Free(masks);
    PyMem_Free(records);
    release(&points);
    release(&index);
    return result;
}

PyDoc_STRVAR(refit_doc,
             "refit(points, dim, mask, tol, threshold, rounds)\n"
             "-> (best_support, centre: bytes | None, radius, mask: bytes | None)\n\n"
             "Least-squares refit on the masked reports and recount, until the inlier set\n"
             "settles (at most `rounds` times). None when a fit fails or support drops\n"
             "below the threshold; best_support is the largest support counted.");

static PyObject *refit(PyObject *self, PyObject *args)
{
    Buffer points = {0}, mask_in = {0};
    int d, threshold, rounds;
    double tol;
    Py_ssize_t m;
    PyObject *result = NULL;
    double *scratch = NULL;
    (void)self;
    if (!PyArg_ParseTuple(args, "y*iy*dii", &points.view, &d, &mask_in.view, &tol, &threshold,
                          &rounds))
        return NULL;
    points.held = mask_in.held = 1;
    if (check_points(points.view.len, d, &m) != 0)
        goto done;
    if (mask_in.view.len != m) {
        PyErr_Format(PyExc_ValueError, "mask has %zd entries for %zd points",
                     mask_in.view.len, m);
        goto done;
    }
    /* Inlier coordinates, then the fits' work space, then two masks. */
    scratch = PyMem_Malloc(sizeof(double) * (size_t)(m * d + m * (d + 2)) + 2 * (size_t)m);
    if (scratch == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    const double *pts = points.view.buf;
    double *inliers = scratch, *work = scratch + m * d;
    uint8_t *mask = (uint8_t *)(work + m * (d + 2)), *fresh = mask + m;
    for (Py_ssize_t j = 0; j < m; j++)
        mask[j] = ((const uint8_t *)mask_in.view.buf)[j] != 0;
    Py_ssize_t best = 0;
    int accepted = 0;
    double centre[MAX_DIM], radius = 0.0;
    Py_BEGIN_ALLOW_THREADS;
    for (int round = 0; round < rounds; round++) {
        Py_ssize_t n = 0;
        for (Py_ssize_t j = 0; j < m; j++)
            if (mask[j])
                memcpy(inliers + (n++) * d, pts + j * d, sizeof(double) * d);
        double c[MAX_DIM], r;
        if (n == 0 || fit_algebraic(inliers, n, d, work, c, &r) != 0) {
            accepted = 0;
            break;
        }
        double c_geo[MAX_DIM], r_geo = r;
        memcpy(c_geo, c, sizeof c_geo);
        if (n >= d + 1 && refit_geometric(inliers, n, d, work, c_geo, &r_geo) == 0) {
            memcpy(c, c_geo, sizeof c);
            r = r_geo;
        }
        Py_ssize_t support = 0;
        int settled = 1;
        for (Py_ssize_t j = 0; j < m; j++) {
            double dist_sq = 0.0;
            for (int k = 0; k < d; k++) {
                double delta = pts[j * d + k] - c[k];
                dist_sq += delta * delta;
            }
            fresh[j] = fabs(sqrt(dist_sq) - r) <= tol;
            support += fresh[j];
            settled &= fresh[j] == mask[j];
        }
        if (support > best)
            best = support;
        if (support < threshold) {
            accepted = 0;
            break;
        }
        memcpy(mask, fresh, (size_t)m);
        memcpy(centre, c, sizeof centre);
        radius = r;
        accepted = 1;
        if (settled)
            break;
    }
    Py_END_ALLOW_THREADS;
    if (accepted)
        result = Py_BuildValue("ny#dy#", best, (const char *)centre,
                               (Py_ssize_t)(sizeof(double) * d), radius, (const char *)mask, m);
    else
        result = Py_BuildValue("nOdO", best, Py_None, 0.0, Py_None);
done:
    PyMem_Free(scratch);
    release(&points);
    release(&mask_in);
    return result;
}

PyDoc_STRVAR(kasa_waypoints_doc,
             "kasa_waypoints(points, dim, masks, unit) -> bytes (k x d float64)\n\n"
             "The algebraic (Kåsa) waypoint c + r v of every mask's reports; NaN where\n"
             "the mask's normal equations are singular.");

static PyObject *kasa_waypoints(PyObject *self, PyObject *args)
{
    Buffer points = {0}, masks = {0}, unit_in = {0};
    int d;
    Py_ssize_t m;
    PyObject *result = NULL;
    double *design = NULL;
    (void)self;
    if (!PyArg_ParseTuple(args, "y*iy*y*", &points.view, &d, &masks.view, &unit_in.view))
        return NULL;
    points.held = masks.held = unit_in.held = 1;
    if (check_points(points.view.len, d, &m) != 0)
        goto done;
    if (masks.view.len % m != 0) {
        PyErr_SetString(PyExc_ValueError, "masks buffer is not a whole number of rows");
        goto done;
    }
    if (unit_in.view.len != (Py_ssize_t)sizeof(double) * d) {
        PyErr_Format(PyExc_ValueError, "unit must hold %d float64", d);
        goto done;
    }
    Py_ssize_t k = masks.view.len / m;
    int cols = d + 1;
    const double *pts = points.view.buf, *unit = unit_in.view.buf;
    const uint8_t *rows = masks.view.buf;
    design = PyMem_Malloc(sizeof(double) * (size_t)(m * (cols + 1)));
    result = PyBytes_FromStringAndSize(NULL, (Py_ssize_t)sizeof(double) * k * d);
    if (design == NULL || result == NULL) {
        Py_CLEAR(result);
        if (design == NULL)
            PyErr_NoMemory();
        goto done;
    }
    double *out = (double *)PyBytes_AS_STRING(result);
    Py_BEGIN_ALLOW_THREADS;
    double mean[MAX_DIM], scale;
    double *target = design + m * cols;
    kasa_design(pts, m, d, mean, &scale, design, target);
    for (Py_ssize_t s = 0; s < k; s++) {
        double normal[MAX_COLS * MAX_COLS] = {0}, rhs[MAX_COLS] = {0}, sol[MAX_COLS];
        const uint8_t *row = rows + s * m;
        for (Py_ssize_t i = 0; i < m; i++) {
            if (!row[i])
                continue;
            const double *x = design + i * cols;
            for (int a = 0; a < cols; a++) {
                for (int b = 0; b < cols; b++)
                    normal[a * cols + b] += x[a] * x[b];
                rhs[a] += x[a] * target[i];
            }
        }
        double *waypoint = out + s * d;
        if (!(solve_square(normal, rhs, cols, sol) > KASA_MIN_DET)) {
            for (int c = 0; c < d; c++)
                waypoint[c] = NAN;
            continue;
        }
        double radius_sq = sol[d];
        for (int c = 0; c < d; c++)
            radius_sq += sol[c] * sol[c];
        double radius = sqrt(radius_sq); /* NaN when negative: compared as far */
        for (int c = 0; c < d; c++)
            waypoint[c] = mean[c] + scale * (sol[c] + radius * unit[c]);
    }
    Py_END_ALLOW_THREADS;
done:
    PyMem_Free(design);
    release(&points);
    release(&masks);
    release(&unit_in);
    return result;
}

static PyMethodDef methods[] = {
    {"candidate_masks", candidate_masks, METH_VARARGS, candidate_masks_doc},
    {"refit", refit, METH_VARARGS, refit_doc},
    {"kasa_waypoints", kasa_waypoints, METH_VARARGS, kasa_waypoints_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_kernels", "Compiled kernels of the waypoint solver.", -1, methods,
    NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__kernels(void) { return PyModule_Create(&module); }
