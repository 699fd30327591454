/* Ray queries on Embree 4, in packets of 8, with the work around each ray in the same loop.
 *
 * Built with the package (setup.py, into librigkernel.so beside sim/render/kernel.py) and
 * called through ctypes, which releases the GIL: each of the tracer's threads runs one call.
 * Embree is the library embreex bundles, bound at run time with dlopen, so no
 * Embree headers are needed; the declarations below follow Embree 4's documented
 * C API (rtcore.h, rtcore_ray.h), and rig_bind() and rig_version() check the library.
 *
 * Consecutive rays (a point's gather rays, a pixel row's camera rays) go to Embree
 * eight at a time (rtcIntersect8/rtcOccluded8): they share most of their traversal,
 * which embreex's one-ray loop cannot exploit. What numpy would otherwise do per ray
 * (turn a direction into a point's frame, repeat the origin, normalise a shadow ray,
 * pick the side and patch hit) is done as the packets are filled and read.
 */
#include <dlfcn.h>
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define LANES 8

/* The sparse products are bound by vector width: an AVX2 copy beside the baseline one,
 * chosen when the library loads (GCC's function multiversioning, x86-64 Linux). */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define WIDEST_VECTORS __attribute__((target_clones("avx2", "default")))
#else
#define WIDEST_VECTORS
#endif
#define INVALID_ID 0xFFFFFFFFu

typedef void *RTCDevice;
typedef void *RTCScene;
typedef void *RTCGeometry;

struct RTCRay8 {
    float org_x[LANES], org_y[LANES], org_z[LANES], tnear[LANES];
    float dir_x[LANES], dir_y[LANES], dir_z[LANES], time[LANES];
    float tfar[LANES];
    unsigned int mask[LANES], id[LANES], flags[LANES];
} __attribute__((aligned(32)));

struct RTCHit8 {
    float Ng_x[LANES], Ng_y[LANES], Ng_z[LANES];
    float u[LANES], v[LANES];
    unsigned int primID[LANES], geomID[LANES];
    unsigned int instID[1][LANES];
    unsigned int reserved[4][LANES]; /* room for fields a later Embree build may append */
} __attribute__((aligned(32)));

struct RTCRayHit8 {
    struct RTCRay8 ray;
    struct RTCHit8 hit;
} __attribute__((aligned(32)));

enum { GEOMETRY_TRIANGLE = 0, BUFFER_INDEX = 0, BUFFER_VERTEX = 1,
       FORMAT_UINT3 = 0x5003, FORMAT_FLOAT3 = 0x9003, DEVICE_VERSION = 0 };

static RTCDevice (*newDevice)(const char *);
static void (*releaseDevice)(RTCDevice);
static int (*getDeviceError)(RTCDevice);
static ptrdiff_t (*getDeviceProperty)(RTCDevice, int);
static RTCScene (*newScene)(RTCDevice);
static void (*releaseScene)(RTCScene);
static void (*commitScene)(RTCScene);
static RTCGeometry (*newGeometry)(RTCDevice, int);
static void *(*setNewGeometryBuffer)(RTCGeometry, int, unsigned int, int, size_t, size_t);
static void (*commitGeometry)(RTCGeometry);
static unsigned int (*attachGeometry)(RTCScene, RTCGeometry);
static void (*releaseGeometry)(RTCGeometry);
static void (*intersect8)(const int *, RTCScene, struct RTCRayHit8 *, void *);
static void (*occluded8)(const int *, RTCScene, struct RTCRay8 *, void *);

#define BIND(name, symbol) \
    if (!(*(void **)(&name) = dlsym(lib, symbol))) return -2;

/* 0 when bound; -1 the library does not open, -2 a symbol is missing. */
int rig_bind(const char *path) {
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) return -1;
    BIND(newDevice, "rtcNewDevice")
    BIND(releaseDevice, "rtcReleaseDevice")
    BIND(getDeviceError, "rtcGetDeviceError")
    BIND(getDeviceProperty, "rtcGetDeviceProperty")
    BIND(newScene, "rtcNewScene")
    BIND(releaseScene, "rtcReleaseScene")
    BIND(commitScene, "rtcCommitScene")
    BIND(newGeometry, "rtcNewGeometry")
    BIND(setNewGeometryBuffer, "rtcSetNewGeometryBuffer")
    BIND(commitGeometry, "rtcCommitGeometry")
    BIND(attachGeometry, "rtcAttachGeometry")
    BIND(releaseGeometry, "rtcReleaseGeometry")
    BIND(intersect8, "rtcIntersect8")
    BIND(occluded8, "rtcOccluded8")
    return 0;
}

/* Embree's version as MAJOR * 10000 + MINOR * 100 + PATCH, 0 without a device. */
long rig_version(void) {
    RTCDevice device = newDevice(NULL);
    if (!device) return 0;
    long version = (long)getDeviceProperty(device, DEVICE_VERSION);
    releaseDevice(device);
    return version;
}

struct rig_scene {
    RTCDevice device;
    RTCScene scene;
};

/* A committed scene of n triangles (n, 3, 3) float32, or NULL (an Embree error). */
void *rig_scene_new(const float *triangles, long n) {
    RTCDevice device = newDevice(NULL);
    if (!device) return NULL;
    struct rig_scene *handle = malloc(sizeof *handle);
    RTCScene scene = newScene(device);
    RTCGeometry mesh = newGeometry(device, GEOMETRY_TRIANGLE);
    float *vertices = setNewGeometryBuffer(mesh, BUFFER_VERTEX, 0, FORMAT_FLOAT3,
                                           3 * sizeof(float), (size_t)(3 * n));
    unsigned int *index = setNewGeometryBuffer(mesh, BUFFER_INDEX, 0, FORMAT_UINT3,
                                               3 * sizeof(unsigned int), (size_t)n);
    if (handle && vertices && index) {
        memcpy(vertices, triangles, (size_t)n * 9 * sizeof(float));
        for (long i = 0; i < 3 * n; i++) index[i] = (unsigned int)i;
        commitGeometry(mesh);
        attachGeometry(scene, mesh);
    }
    releaseGeometry(mesh);
    commitScene(scene);
    if (!handle || !vertices || !index || getDeviceError(device) != 0) {
        free(handle);
        releaseScene(scene);
        releaseDevice(device);
        return NULL;
    }
    handle->device = device;
    handle->scene = scene;
    return handle;
}

void rig_scene_release(void *handle) {
    struct rig_scene *h = handle;
    if (!h) return;
    releaseScene(h->scene);
    releaseDevice(h->device);
    free(h);
}

static inline RTCScene scene_of(void *handle) { return ((struct rig_scene *)handle)->scene; }

/* Lane q of a packet: the ray o + t d, 0 <= t <= tfar. */
static inline void set_lane(struct RTCRay8 *ray, int q, const float *o, const float *d,
                            float tfar) {
    ray->org_x[q] = o[0]; ray->org_y[q] = o[1]; ray->org_z[q] = o[2]; ray->tnear[q] = 0.0f;
    ray->dir_x[q] = d[0]; ray->dir_y[q] = d[1]; ray->dir_z[q] = d[2]; ray->time[q] = 0.0f;
    ray->tfar[q] = tfar; ray->mask[q] = INVALID_ID; ray->id[q] = 0; ray->flags[q] = 0;
}

/* Lanes of rays base.. of n rays (n, 3) with lengths tmax (NULL: unbounded); returns how
 * many lanes are live (the rest repeat ray base, invalid). */
static inline int fill_from_arrays(struct RTCRay8 *ray, int *valid, long base, long n,
                                   const float *o, const float *d, const float *tmax) {
    int m = n - base < LANES ? (int)(n - base) : LANES;
    for (int q = 0; q < LANES; q++) {
        long i = base + (q < m ? q : 0);
        valid[q] = q < m ? -1 : 0;
        set_lane(ray, q, o + 3 * i, d + 3 * i, tmax ? tmax[i] : INFINITY);
    }
    return m;
}

/* Lane q: the segment from o towards y, `shorten` short of y; live only when asked and
 * longer than that. */
static inline void set_segment(struct RTCRay8 *ray, int *valid, int q, int live,
                               const float *o, const float *y, float shorten) {
    float d[3] = {y[0] - o[0], y[1] - o[1], y[2] - o[2]};
    float dist = sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    float far = dist - shorten;
    valid[q] = live && far > 0.0f ? -1 : 0;
    if (dist > 0.0f) {
        d[0] /= dist; d[1] /= dist; d[2] /= dist;
    }
    set_lane(ray, q, o, d, far);
}

static inline void trace_closest(RTCScene scene, const int *valid, struct RTCRayHit8 *rh) {
    for (int q = 0; q < LANES; q++) rh->hit.geomID[q] = rh->hit.primID[q] = INVALID_ID;
    intersect8(valid, scene, rh, NULL);
}

/* Closest hits of n rays: prim (-1 on a miss), t, u, v and, when ng is not NULL, Embree's
 * unnormalised geometric normal (n, 3). tmax NULL: unbounded. */
void rig_intersect(void *handle, long n, const float *o, const float *d, const float *tmax,
                   int32_t *prim, float *t, float *u, float *v, float *ng) {
    RTCScene scene = scene_of(handle);
    struct RTCRayHit8 rh;
    int valid[LANES];
    for (long base = 0; base < n; base += LANES) {
        int m = fill_from_arrays(&rh.ray, valid, base, n, o, d, tmax);
        trace_closest(scene, valid, &rh);
        for (int q = 0; q < m; q++) {
            long i = base + q;
            int hit = rh.hit.geomID[q] != INVALID_ID;
            prim[i] = hit ? (int32_t)rh.hit.primID[q] : -1;
            t[i] = hit ? rh.ray.tfar[q] : INFINITY;
            u[i] = rh.hit.u[q];
            v[i] = rh.hit.v[q];
            if (ng) {
                ng[3 * i] = rh.hit.Ng_x[q];
                ng[3 * i + 1] = rh.hit.Ng_y[q];
                ng[3 * i + 2] = rh.hit.Ng_z[q];
            }
        }
    }
}

/* Whether something lies on each of n rays before tmax[i] (1) or not (0). */
void rig_occluded(void *handle, long n, const float *o, const float *d, const float *tmax,
                  uint8_t *blocked) {
    RTCScene scene = scene_of(handle);
    struct RTCRay8 ray;
    int valid[LANES];
    for (long base = 0; base < n; base += LANES) {
        int m = fill_from_arrays(&ray, valid, base, n, o, d, tmax);
        occluded8(valid, scene, &ray, NULL);
        for (int q = 0; q < m; q++) blocked[base + q] = ray.tfar[q] == -INFINITY;
    }
}

/* The shadow segments from n origins (n, 3) to k targets each (n, k, 3), flattened to
 * r = i * k + j, of the points with live[i]: blocked[r] when
 * something lies on the segment shortened by `shorten` at its far end (a segment no
 * longer than that, or of a point not live, is never blocked). */
static void shadow_segments(RTCScene scene, long n, long k, const float *origins,
                            const float *targets, float shorten, const uint8_t *live,
                            uint8_t *blocked) {
    struct RTCRay8 ray;
    int valid[LANES];
    long total = n * k;
    for (long base = 0; base < total; base += LANES) {
        int m = total - base < LANES ? (int)(total - base) : LANES;
        for (int q = 0; q < LANES; q++) {
            long r = base + (q < m ? q : 0);
            set_segment(&ray, valid, q, q < m && live[r / k], origins + 3 * (r / k),
                        targets + 3 * r, shorten);
        }
        occluded8(valid, scene, &ray, NULL);
        for (int q = 0; q < m; q++) blocked[base + q] = valid[q] && ray.tfar[q] == -INFINITY;
    }
}

/* The label of the side each of `rays` rays per point hits, flattened to r = i * rays + j:
 * directions `local` about +z turned into the point's frame (n, 3, 3) (rows tangent,
 * bitangent, normal). local is (count, rays, 3) with set pick[i] for point i, or
 * (n, rays, 3) when pick is NULL. origins are (n, 3), or (n, rays, 3) with per_ray.
 * labels[2 * prim + back] names the side hit (back: the direction along Embree's Ng);
 * a miss gives `miss`. */
void rig_gather(void *handle, long n, long rays, const float *origins, int per_ray,
                const float *frames, const float *local, const int64_t *pick,
                const int32_t *labels, int32_t miss, int32_t *out) {
    RTCScene scene = scene_of(handle);
    struct RTCRayHit8 rh;
    int valid[LANES];
    long total = n * rays;
    for (long base = 0; base < total; base += LANES) {
        int m = total - base < LANES ? (int)(total - base) : LANES;
        for (int q = 0; q < LANES; q++) {
            long r = base + (q < m ? q : 0), i = r / rays, j = r % rays;
            const float *f = frames + 9 * i;
            const float *l = local + 3 * (rays * (pick ? pick[i] : i) + j);
            float d[3] = {l[0] * f[0] + l[1] * f[3] + l[2] * f[6],
                          l[0] * f[1] + l[1] * f[4] + l[2] * f[7],
                          l[0] * f[2] + l[1] * f[5] + l[2] * f[8]};
            valid[q] = q < m ? -1 : 0;
            set_lane(&rh.ray, q, origins + 3 * (per_ray ? r : i), d, INFINITY);
        }
        trace_closest(scene, valid, &rh);
        for (int q = 0; q < m; q++) {
            int32_t label = miss;
            if (rh.hit.geomID[q] != INVALID_ID) {
                float facing = rh.ray.dir_x[q] * rh.hit.Ng_x[q] + rh.ray.dir_y[q] * rh.hit.Ng_y[q]
                             + rh.ray.dir_z[q] * rh.hit.Ng_z[q];
                label = labels[2 * (long)rh.hit.primID[q] + (facing >= 0.0f)];
            }
            out[base + q] = label;
        }
    }
}

/* Unoccluded irradiance per unit radiance of a Lambertian polygon of V <= 8 vertices at p
 * with unit normal nn, by Lambert's formula E / L = 1/2 sum theta_i (n . g_i) (see
 * lights.polygon_irradiance); *above: how many vertices lie above the tangent plane. */
static double polygon_irradiance(int V, const double *vertices, const double *p,
                                 const double *nn, int *above) {
    float r[8][3];
    *above = 0;
    for (int k = 0; k < V; k++) {
        const double *v = vertices + 3 * k;
        double x = v[0] - p[0], y = v[1] - p[1], z = v[2] - p[2];
        *above += x * nn[0] + y * nn[1] + z * nn[2] > 0.0;
        double length = sqrt(x * x + y * y + z * z);
        double inverse = length > 0.0 ? 1.0 / length : 0.0;
        r[k][0] = (float)(x * inverse); r[k][1] = (float)(y * inverse);
        r[k][2] = (float)(z * inverse);
    }
    float n0 = (float)nn[0], n1 = (float)nn[1], n2 = (float)nn[2];
    double sum = 0.0;
    for (int k = 0; k < V; k++) {
        const float *a = r[k], *b = r[(k + 1) % V];
        float cx = a[1] * b[2] - a[2] * b[1];
        float cy = a[2] * b[0] - a[0] * b[2];
        float cz = a[0] * b[1] - a[1] * b[0];
        float sine = sqrtf(cx * cx + cy * cy + cz * cz);
        float theta = atan2f(sine, a[0] * b[0] + a[1] * b[1] + a[2] * b[2]);
        if (sine > 0.0f) sum += (double)(theta * (cx * n0 + cy * n1 + cz * n2) / sine);
    }
    return 0.5 * fabs(sum);
}

/* Direct irradiance per unit radiance from a Lambertian quad (4, 3) with unit normal
 * light_normal, at n points (n, 3) with unit normals (n, 3): the exact unoccluded value
 * times the visible share of k shadow rays each, to the light points targets (n, k, 3)
 * with area Jacobians jacobian (n, k) (lights.direct_irradiance's ratio estimator).
 * state[i]: 0 estimate[i] is the answer, 1 the quad crosses the point's horizon (the
 * caller samples it), 2 no light can arrive (estimate 0), 3 out of memory. */
void rig_direct_quad(void *handle, long n, long k, const double *points, const double *normals,
                     double eps, const double *corners, const double *light_normal,
                     const float *targets, const double *jacobian, double *estimate,
                     uint8_t *state) {
    const double *ln = light_normal;
    float *origins = calloc((size_t)(n > 0 ? n : 1) * 3, sizeof(float));
    uint8_t *blocked = malloc((size_t)(n * k > 0 ? n * k : 1));
    uint8_t *seen = calloc((size_t)(n > 0 ? n : 1), 1);
    if (!origins || !blocked || !seen) {
        for (long i = 0; i < n; i++) state[i] = 3;
        free(origins);
        free(blocked);
        free(seen);
        return;
    }
    for (long i = 0; i < n; i++) {
        const double *p = points + 3 * i, *nn = normals + 3 * i;
        int above;
        estimate[i] = polygon_irradiance(4, corners, p, nn, &above);
        double front = (p[0] - corners[0]) * ln[0] + (p[1] - corners[1]) * ln[1]
                     + (p[2] - corners[2]) * ln[2];
        state[i] = !(front > 0.0) || above == 0 ? 2 : above < 4 ? 1 : 0;
        for (int c = 0; c < 3; c++) origins[3 * i + c] = (float)(p[c] + eps * nn[c]);
    }
    /* the shadow rays of the points that see the whole quad, in packets across points */
    for (long i = 0; i < n; i++) seen[i] = state[i] == 0;
    shadow_segments(scene_of(handle), n, k, origins, targets, (float)(3.0 * eps), seen,
                    blocked);
    for (long i = 0; i < n; i++) {
        if (state[i] != 0) {
            estimate[i] = 0.0;
            continue;
        }
        long hidden = 0;
        for (long j = 0; j < k; j++) hidden += blocked[i * k + j];
        if (hidden == k) {
            estimate[i] = 0.0;
        } else if (hidden > 0) { /* a penumbra: the visible share of the unoccluded integrand */
            const double *p = points + 3 * i, *nn = normals + 3 * i;
            double total_w = 0.0, visible = 0.0;
            for (long j = 0; j < k; j++) {
                const float *y = targets + 3 * (i * k + j);
                double dm[3] = {y[0] - p[0], y[1] - p[1], y[2] - p[2]};
                double r2 = dm[0] * dm[0] + dm[1] * dm[1] + dm[2] * dm[2];
                double at_point = dm[0] * nn[0] + dm[1] * nn[1] + dm[2] * nn[2];
                double at_light = -(dm[0] * ln[0] + dm[1] * ln[1] + dm[2] * ln[2]);
                double w = (at_point > 0.0 ? at_point : 0.0) * (at_light > 0.0 ? at_light : 0.0)
                         * jacobian[i * k + j] / (r2 * r2);
                total_w += w;
                if (!blocked[i * k + j]) visible += w;
            }
            estimate[i] *= visible / (total_w > 0.0 ? total_w : 1.0);
        }
    }
    free(origins);
    free(blocked);
    free(seen);
}

/* out (rows, cols) = A X for a CSR matrix A (indptr int64, indices int32, data float32)
 * and a dense row-major X (., cols) float32: the radiosity bounces and the gather's
 * tallies (scipy's product holds the GIL; this one runs on every thread at once). */
WIDEST_VECTORS
void rig_csr_dense(long rows, const int64_t *indptr, const int32_t *indices, const float *data,
                   const float *X, long cols, float *out) {
    for (long i = 0; i < rows; i++) {
        float *o = out + i * cols;
        memset(o, 0, (size_t)cols * sizeof(float));
        for (int64_t e = indptr[i]; e < indptr[i + 1]; e++) {
            const float *x = X + (long)indices[e] * cols;
            float a = data[e];
            for (long c = 0; c < cols; c++) o[c] += a * x[c];
        }
    }
}
