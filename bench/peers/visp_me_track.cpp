// The C++ peer of bench/bench_cpp_peer.py: ViSP's moving-edges trackers on a folder of frames.
//
// Tracks one target through PNG frames with ViSP (Debian's libvisp-dev, 3.5):
//   ellipse  a disc: one vpMeEllipse, initialised on the first frame by a least-squares fit
//            to points of the true rim (initTracking(I, points)), then track() each frame;
//   lines    a plain quadrilateral card: four vpMeLine, one per side, each initialised on
//            the first frame between two points of its side (the true side shrunk by 15 %
//            at each end), then track() each frame; the corners are the intersections of
//            consecutive lines (vpMeLine::intersection), and each side's sites are then
//            kept between its two corners (SideLine::keep_between, below).
// All frames are read (and converted to 8-bit grey by vpImageIo) before the first track, so
// the times are those of the tracking calls alone: per frame, the wall time of
// vpMeEllipse::track, or of the four vpMeLine::track, the four intersections and the four
// keep_between.
//
// Build (bench/bench_cpp_peer.py does this):
//   g++ -O2 -o visp_me_track visp_me_track.cpp $(pkg-config --cflags --libs visp)
//
// Usage:
//   visp_me_track ellipse|lines FRAMES_LIST INIT [--range R] [--sample-step S]
//                 [--threshold T] [--mask-size M] [--mask-number N] [--mu1 X] [--mu2 X]
//                 [--strip K] [--ntotal-sample N] [--points-to-track N] [--clip-px M]
//                 [--dump-sites FILE]
// The options set the vpMe of every tracker (defaults: ViSP's tutorial values for range and
// threshold, a 3 deg / 3 px sample step); --clip-px is the margin of SideLine::keep_between
// (below; negative: not done), --dump-sites writes each frame's line sites ("frame side u v").
// FRAMES_LIST: one PNG path a line, the first being the initialisation frame.
// INIT: one "u v" pair a line (px; OpenCV's convention, pixel centres at integers, which is
// ViSP's too: vpImagePoint(i = v, j = u)): for ellipse, at least 5 points on the rim; for
// lines, the 4 corners in order around the card.
//
// Output (stdout, tab-separated, a header line first; "#" lines are comments):
//   ellipse: frame ms status sites uc vc n20 n11 n02 a b e
//            (centre px; the normalised centred second moments n_ij = mu_ij / m00, px^2,
//            n20 along u, n02 along v; a >= b the semi-axes, px; e the major axis' angle
//            from the u axis towards v, rad)
//   lines:   frame ms status sites u0 v0 u1 v1 u2 v2 u3 v3   (the corners)
// status is "ok", "init" (frame 0, no time) or "lost" (ViSP threw: the tracker stops and the
// later frames are "lost" with NaN results); sites is the number of moving edges kept.

#include <visp3/core/vpImage.h>
#include <visp3/core/vpImagePoint.h>
#include <visp3/io/vpImageIo.h>
#include <visp3/me/vpMe.h>
#include <visp3/me/vpMeEllipse.h>
#include <visp3/me/vpMeLine.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <list>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

namespace {

struct Options {
  std::string mode, frames_list, init;
  unsigned int range = 25, mask_size = 5, mask_number = 180;
  double sample_step = 3.0, threshold = 15000.0, mu1 = 0.5, mu2 = 0.5;
  int strip = 2, ntotal_sample = -1, points_to_track = -1;
  double clip_px = 3.0;
  std::string dump_sites;
};

[[noreturn]] void usage(const std::string &why)
{
  std::cerr << "visp_me_track: " << why << "\n"
            << "usage: visp_me_track ellipse|lines FRAMES_LIST INIT [--range R] "
               "[--sample-step S] [--threshold T] [--mask-size M] [--mask-number N] "
               "[--mu1 X] [--mu2 X] [--strip K] [--ntotal-sample N] [--points-to-track N] "
               "[--clip-px M] [--dump-sites FILE]\n";
  std::exit(2);
}

Options parse(int argc, char **argv)
{
  Options o;
  std::vector<std::string> pos;
  for (int k = 1; k < argc; ++k) {
    std::string a = argv[k];
    if (a.rfind("--", 0) == 0) {
      if (k + 1 >= argc)
        usage(a + ": expected a value");
      std::string v = argv[++k];
      if (a == "--range") o.range = std::stoul(v);
      else if (a == "--sample-step") o.sample_step = std::stod(v);
      else if (a == "--threshold") o.threshold = std::stod(v);
      else if (a == "--mask-size") o.mask_size = std::stoul(v);
      else if (a == "--mask-number") o.mask_number = std::stoul(v);
      else if (a == "--mu1") o.mu1 = std::stod(v);
      else if (a == "--mu2") o.mu2 = std::stod(v);
      else if (a == "--strip") o.strip = std::stoi(v);
      else if (a == "--ntotal-sample") o.ntotal_sample = std::stoi(v);
      else if (a == "--points-to-track") o.points_to_track = std::stoi(v);
      else if (a == "--clip-px") o.clip_px = std::stod(v);
      else if (a == "--dump-sites") o.dump_sites = v;
      else usage("unknown option " + a);
    } else {
      pos.push_back(a);
    }
  }
  if (pos.size() != 3)
    usage("expected MODE FRAMES_LIST INIT");
  o.mode = pos[0];
  o.frames_list = pos[1];
  o.init = pos[2];
  if (o.mode != "ellipse" && o.mode != "lines")
    usage("mode: expected ellipse or lines, got " + o.mode);
  return o;
}

std::vector<std::string> read_lines(const std::string &path)
{
  std::ifstream f(path);
  if (!f)
    usage("cannot read " + path);
  std::vector<std::string> out;
  std::string line;
  while (std::getline(f, line))
    if (!line.empty() && line[0] != '#')
      out.push_back(line);
  return out;
}

std::vector<vpImagePoint> read_points(const std::string &path)
{
  std::vector<vpImagePoint> pts;
  for (const std::string &line : read_lines(path)) {
    std::istringstream s(line);
    double u, v;
    if (!(s >> u >> v))
      usage(path + ": expected 'u v' lines, got '" + line + "'");
    pts.emplace_back(v, u);  // vpImagePoint(i, j): row, column
  }
  return pts;
}

vpMe make_me(const Options &o)
{
  vpMe me;
  me.setRange(o.range);
  me.setSampleStep(o.sample_step);
  me.setThreshold(o.threshold);
  me.setMaskSize(o.mask_size);
  me.setMaskNumber(o.mask_number);
  me.setMu1(o.mu1);
  me.setMu2(o.mu2);
  me.setStrip(o.strip);
  if (o.ntotal_sample > 0)
    me.setNbTotalSample(o.ntotal_sample);
  if (o.points_to_track > 0)
    me.setPointsToTrack(o.points_to_track);
  return me;
}

const double NaN = std::numeric_limits<double>::quiet_NaN();

void print_ellipse(size_t k, double ms, const char *status, vpMeEllipse *e)
{
  std::printf("%zu\t%.6f\t%s", k, ms, status);
  if (e == nullptr) {
    std::printf("\t0");
    for (int i = 0; i < 8; ++i)
      std::printf("\tnan");
  } else {
    vpImagePoint c = e->getCenter();
    vpColVector nij = e->get_nij(), abe = e->get_ABE();
    std::printf("\t%u\t%.6f\t%.6f\t%.8g\t%.8g\t%.8g\t%.6f\t%.6f\t%.8f", e->numberOfSignal(),
                c.get_u(), c.get_v(), nij[0], nij[1], nij[2], abe[0], abe[1], abe[2]);
  }
  std::printf("\n");
}

void print_lines(size_t k, double ms, const char *status, int sites,
                 const std::vector<vpImagePoint> *corners)
{
  std::printf("%zu\t%.6f\t%s\t%d", k, ms, status, sites);
  for (int i = 0; i < 4; ++i) {
    if (corners == nullptr)
      std::printf("\tnan\tnan");
    else
      std::printf("\t%.6f\t%.6f", (*corners)[i].get_u(), (*corners)[i].get_v());
  }
  std::printf("\n");
}

// One side of the card: a vpMeLine whose sites are kept between the card's two corners.
// vpMeLine adds sites past its extremities every frame (seekExtremities) and only resamples
// between the extremities of the sites it still has, so on its own a side grows past the
// corners onto the background's edges (here wood grain nearly parallel to the side, which
// then turns the line) or shrinks to the few sites that survive a fast motion. After each
// frame's track, keep_between(): the sites beyond the corners (less margin_px) are removed,
// the extremities are set to the corners (less margin_px) and ViSP's own reSample() refills
// the side at the sample step where it has under 90 % of its sites -- what ViSP's
// model-based edge tracker does for the visible segment of each projected model line.
class SideLine : public vpMeLine
{
public:
  void keep_between(const vpImage<unsigned char> &I, const vpImagePoint &a,
                    const vpImagePoint &b, double margin_px)
  {
    double di = b.get_i() - a.get_i(), dj = b.get_j() - a.get_j();
    double len = std::sqrt(di * di + dj * dj);
    if (len <= 2 * margin_px + 2.0)
      return;
    double lo = margin_px / len, hi = 1.0 - margin_px / len;
    for (auto it = list.begin(); it != list.end();) {
      double t = ((it->ifloat - a.get_i()) * di + (it->jfloat - a.get_j()) * dj) / (len * len);
      if (t < lo || t > hi)
        it = list.erase(it);
      else
        ++it;
    }
    set_end(PExt[0], a.get_i() + lo * di, a.get_j() + lo * dj);
    set_end(PExt[1], a.get_i() + hi * di, a.get_j() + hi * dj);
    reSample(I);
  }

private:
  static void set_end(vpMeSite &p, double i, double j)
  {
    p.ifloat = i;
    p.jfloat = j;
    p.i = static_cast<int>(i);
    p.j = static_cast<int>(j);
  }
};

bool corners_of(const std::vector<SideLine> &lines, std::vector<vpImagePoint> &corners)
{
  // corner i is where side i-1 (from corner i-1 to i) meets side i (from corner i to i+1)
  for (int i = 0; i < 4; ++i)
    if (!vpMeLine::intersection(lines[(i + 3) % 4], lines[i], corners[i]))
      return false;
  return true;
}

void keep_between_corners(std::vector<SideLine> &lines, const vpImage<unsigned char> &I,
                          const std::vector<vpImagePoint> &corners, double margin_px)
{
  for (int i = 0; i < 4; ++i)
    lines[i].keep_between(I, corners[i], corners[(i + 1) % 4], margin_px);
}

double ms_since(std::chrono::steady_clock::time_point t0)
{
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
      .count();
}

}  // namespace

int main(int argc, char **argv)
{
  Options o = parse(argc, argv);
  std::vector<std::string> paths = read_lines(o.frames_list);
  std::vector<vpImagePoint> init = read_points(o.init);
  if (paths.size() < 2)
    usage("expected at least 2 frames");
  if (o.mode == "ellipse" && init.size() < 5)
    usage("ellipse: expected at least 5 rim points");
  if (o.mode == "lines" && init.size() != 4)
    usage("lines: expected 4 corners");

  // every frame decoded before tracking: I/O is not the tracker's time
  std::vector<vpImage<unsigned char> > frames(paths.size());
  for (size_t k = 0; k < paths.size(); ++k)
    vpImageIo::read(frames[k], paths[k]);

  vpMe me = make_me(o);
  std::printf("# visp_me_track %s, ViSP %d.%d.%d: range %u, sample_step %g, threshold %g, "
              "mask_size %u, mask_number %u, mu1 %g, mu2 %g, strip %d, %zu frames %ux%u\n",
              o.mode.c_str(), VISP_VERSION_MAJOR, VISP_VERSION_MINOR, VISP_VERSION_PATCH, o.range,
              o.sample_step, o.threshold, o.mask_size, o.mask_number, o.mu1, o.mu2, o.strip, paths.size(), frames[0].getWidth(),
              frames[0].getHeight());

  if (o.mode == "ellipse") {
    std::printf("frame\tms\tstatus\tsites\tuc\tvc\tn20\tn11\tn02\ta\tb\te\n");
    vpMeEllipse ellipse;
    ellipse.setMe(&me);
    ellipse.setDisplay(vpMeSite::NONE);
    try {
      ellipse.initTracking(frames[0], init);
    } catch (const vpException &ex) {
      std::cerr << "visp_me_track: initTracking failed: " << ex.getMessage() << "\n";
      return 1;
    }
    print_ellipse(0, NaN, "init", &ellipse);
    bool lost = false;
    for (size_t k = 1; k < frames.size(); ++k) {
      if (lost) {
        print_ellipse(k, NaN, "lost", nullptr);
        continue;
      }
      auto t0 = std::chrono::steady_clock::now();
      try {
        ellipse.track(frames[k]);
      } catch (const vpException &ex) {
        lost = true;
        std::printf("# frame %zu: %s\n", k, ex.getMessage());
        print_ellipse(k, ms_since(t0), "lost", nullptr);
        continue;
      }
      print_ellipse(k, ms_since(t0), "ok", &ellipse);
    }
  } else {
    std::printf("frame\tms\tstatus\tsites\tu0\tv0\tu1\tv1\tu2\tv2\tu3\tv3\n");
    std::vector<SideLine> lines(4);
    std::vector<vpImagePoint> corners(4);
    const double shrink = 0.15;
    try {
      for (int i = 0; i < 4; ++i) {
        const vpImagePoint &a = init[i], &b = init[(i + 1) % 4];
        vpImagePoint p1(a.get_i() + shrink * (b.get_i() - a.get_i()),
                        a.get_j() + shrink * (b.get_j() - a.get_j()));
        vpImagePoint p2(b.get_i() + shrink * (a.get_i() - b.get_i()),
                        b.get_j() + shrink * (a.get_j() - b.get_j()));
        lines[i].setMe(&me);
        lines[i].setDisplay(vpMeSite::NONE);
        lines[i].initTracking(frames[0], p1, p2);
      }
    } catch (const vpException &ex) {
      std::cerr << "visp_me_track: initTracking failed: " << ex.getMessage() << "\n";
      return 1;
    }
    int sites = 0;
    for (auto &l : lines)
      sites += static_cast<int>(l.numberOfSignal());
    bool ok = corners_of(lines, corners);
    if (ok && o.clip_px >= 0)
      keep_between_corners(lines, frames[0], corners, o.clip_px);
    print_lines(0, NaN, ok ? "init" : "lost", sites, ok ? &corners : nullptr);
    bool lost = !ok;
    std::FILE *dump = o.dump_sites.empty() ? nullptr : std::fopen(o.dump_sites.c_str(), "w");
    for (size_t k = 1; k < frames.size(); ++k) {
      if (lost) {
        print_lines(k, NaN, "lost", 0, nullptr);
        continue;
      }
      auto t0 = std::chrono::steady_clock::now();
      try {
        for (auto &l : lines)
          l.track(frames[k]);
        ok = corners_of(lines, corners);
        if (ok && o.clip_px >= 0)
          keep_between_corners(lines, frames[k], corners, o.clip_px);
      } catch (const vpException &ex) {
        std::printf("# frame %zu: %s\n", k, ex.getMessage());
        ok = false;
      }
      double ms = ms_since(t0);
      sites = 0;
      for (auto &l : lines)
        sites += static_cast<int>(l.numberOfSignal());
      lost = !ok;
      print_lines(k, ms, ok ? "ok" : "lost", sites, ok ? &corners : nullptr);
      if (dump)
        for (int i = 0; i < 4; ++i)
          for (const vpMeSite &p : lines[i].getMeList())
            std::fprintf(dump, "%zu %d %.2f %.2f\n", k, i, p.jfloat, p.ifloat);
    }
    if (dump)
      std::fclose(dump);
  }
  return 0;
}
