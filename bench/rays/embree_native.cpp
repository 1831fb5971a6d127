// Native Embree 3 on the rays `ray_dump` writes: rtcOccluded1 / rtcIntersect1 in a loop (and
// rtcIntersect1M streams of 64 rays, the coherent-context variant), 1 and 2 threads, best of 5.
//
// Built by bench/rays/native.sh against the mitsuba wheel's libembree3 (3.13, API namespace
// `mitsuba`); no Python in the loop, so this is Embree's own speed, unlike embree_side.py.
//
//   embree_native DUMP_DIR [CASES...]      (cases: ico cornell mc; default all three)
//
// Sender and receiver surfaces: Embree has no id filter without a filter callback (which would
// slow it), so `cornell` trims the segment to [1e-4, 1 - 1e-4] and `mc` starts at t = 1e-3.
// Prints Mrays/s and agreement with our answers (C_occ.u8, C_hit.u32).
#include <embree3/rtcore.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <string>
#include <thread>
#include <vector>

RTC_NAMESPACE_USE

template <class T>
static std::vector<T> load(const std::string& path) {
  std::ifstream f(path, std::ios::binary | std::ios::ate);
  if (!f) {
    std::fprintf(stderr, "cannot read %s\n", path.c_str());
    std::exit(2);
  }
  std::streamsize n = f.tellg();
  f.seekg(0);
  std::vector<T> v(n / sizeof(T));
  f.read(reinterpret_cast<char*>(v.data()), n);
  return v;
}

template <class F>
static double best_of(int reps, F f) {
  double best = std::numeric_limits<double>::infinity();
  for (int r = 0; r < reps; r++) {
    auto t = std::chrono::steady_clock::now();
    f();
    best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count());
  }
  return best;
}

// Runs body(begin, end) over [0, n) split into `threads` contiguous parts.
template <class F>
static void parallel(size_t n, int threads, F body) {
  if (threads == 1) {
    body(size_t(0), n);
    return;
  }
  std::vector<std::thread> pool;
  for (int k = 0; k < threads; k++) {
    size_t a = n * k / threads, b = n * (k + 1) / threads;
    pool.emplace_back([=] { body(a, b); });
  }
  for (auto& t : pool) t.join();
}

int main(int argc, char** argv) {
  std::string dir = argc > 1 ? argv[1] : "target/rays";
  std::vector<std::string> cases;
  for (int i = 2; i < argc; i++) cases.push_back(argv[i]);
  if (cases.empty()) cases = {"ico", "cornell", "mc"};
  RTCDevice device = rtcNewDevice(nullptr);
  for (const auto& c : cases) {
    auto tris = load<float>(dir + "/" + c + "_tris.f32");
    auto org = load<float>(dir + "/" + c + "_org.f32");
    auto dirs = load<float>(dir + "/" + c + "_dir.f32");
    auto tmax = load<float>(dir + "/" + c + "_tmax.f32");
    auto ours_occ = load<uint8_t>(dir + "/" + c + "_occ.u8");
    auto ours_hit = load<uint32_t>(dir + "/" + c + "_hit.u32");
    size_t nt = tris.size() / 9, n = tmax.size();
    float tnear = 0.0f, trim = 0.0f;
    if (c == "cornell") tnear = trim = 1e-4f;
    if (c == "mc") tnear = 1e-3f;

    auto t0 = std::chrono::steady_clock::now();
    RTCScene scene = rtcNewScene(device);
    RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
    float* vb = (float*)rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                3 * sizeof(float), 3 * nt);
    unsigned* ib = (unsigned*)rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0,
                                                      RTC_FORMAT_UINT3, 3 * sizeof(unsigned), nt);
    std::copy(tris.begin(), tris.end(), vb);
    for (size_t i = 0; i < 3 * nt; i++) ib[i] = unsigned(i);
    rtcCommitGeometry(geom);
    rtcAttachGeometry(scene, geom);
    rtcReleaseGeometry(geom);
    rtcCommitScene(scene);
    double build = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    auto make = [&](size_t i, RTCRay& r) {
      r.org_x = org[3 * i];
      r.org_y = org[3 * i + 1];
      r.org_z = org[3 * i + 2];
      r.dir_x = dirs[3 * i];
      r.dir_y = dirs[3 * i + 1];
      r.dir_z = dirs[3 * i + 2];
      r.tnear = tnear;
      r.tfar = std::isinf(tmax[i]) || tmax[i] > 1e30f ? std::numeric_limits<float>::infinity()
                                                       : tmax[i] - trim;
      r.time = 0.0f;
      r.mask = 0xFFFFFFFFu;
      r.id = 0;
      r.flags = 0;
    };
    std::vector<uint8_t> occ(n);
    std::vector<uint32_t> hit(n);
    auto occluded = [&](size_t a, size_t b) {
      RTCIntersectContext ctx;
      rtcInitIntersectContext(&ctx);
      for (size_t i = a; i < b; i++) {
        RTCRay r;
        make(i, r);
        rtcOccluded1(scene, &ctx, &r);
        occ[i] = r.tfar < 0.0f;
      }
    };
    auto closest = [&](size_t a, size_t b) {
      RTCIntersectContext ctx;
      rtcInitIntersectContext(&ctx);
      for (size_t i = a; i < b; i++) {
        RTCRayHit rh;
        make(i, rh.ray);
        rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
        rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
        rtcIntersect1(scene, &ctx, &rh);
        hit[i] = rh.hit.geomID == RTC_INVALID_GEOMETRY_ID ? 0xFFFFFFFFu : rh.hit.primID;
      }
    };
    auto stream = [&](size_t a, size_t b) {
      RTCIntersectContext ctx;
      rtcInitIntersectContext(&ctx);
      ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
      RTCRayHit buf[64];
      for (size_t i = a; i < b; i += 64) {
        unsigned m = unsigned(std::min<size_t>(64, b - i));
        for (unsigned k = 0; k < m; k++) {
          make(i + k, buf[k].ray);
          buf[k].hit.geomID = RTC_INVALID_GEOMETRY_ID;
          buf[k].hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
        }
        rtcIntersect1M(scene, &ctx, buf, m, sizeof(RTCRayHit));
        for (unsigned k = 0; k < m; k++)
          hit[i + k] = buf[k].hit.geomID == RTC_INVALID_GEOMETRY_ID ? 0xFFFFFFFFu : buf[k].hit.primID;
      }
    };
    std::printf("embree native %s: %zu tris, %zu rays, build+commit %.1f ms\n", c.c_str(), nt, n,
                build * 1e3);
    for (int threads : {1, 2}) {
      double t_occ = best_of(5, [&] { parallel(n, threads, occluded); });
      double t_hit = best_of(5, [&] { parallel(n, threads, closest); });
      size_t agree_hit = 0, agree_occ = 0, occ_n = 0;
      for (size_t i = 0; i < n; i++) {
        agree_hit += hit[i] == ours_hit[i];
        agree_occ += occ[i] == ours_occ[i];
        occ_n += occ[i];
      }
      double t_str = best_of(5, [&] { parallel(n, threads, stream); });
      std::printf(
          "  %d thread%s: occluded %.2f Mrays/s, closest %.2f Mrays/s, closest 1M-stream(64, "
          "coherent) %.2f Mrays/s; occluded fraction %.4f; agreement with ours: occluded %.5f, "
          "closest triangle %.5f\n",
          threads, threads == 1 ? "" : "s", n / t_occ / 1e6, n / t_hit / 1e6, n / t_str / 1e6,
          double(occ_n) / n, double(agree_occ) / n, double(agree_hit) / n);
    }
    rtcReleaseScene(scene);
  }
  rtcReleaseDevice(device);
  return 0;
}
