// The bad-input corpus (issue 10, "Checks that keep it so"): for every class of defect the issue
// lists, inputs written by this test are given to the real tinviz executable, and each run must
// end in bounded time and memory with one line that names the file or field and the problem,
// a non-zero exit status, and nothing created: no output file or folder, no temporary.
//
// Every run is a child process started with fork/execv and an argument vector (never a shell),
// in the case's own folder as working directory and with TMPDIR inside it, so anything it
// leaves behind shows as a change of that folder. wait4 gives the child's own peak resident
// memory (ru_maxrss) and the wall time is measured around it; a run past kKillAfterSeconds is
// killed and reported as a hang. Commands that render run on both backends.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdint>
#include <cstring>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <sys/resource.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>
#include <vector>

#include <png.h>

#include "host/io/tiff_writer.h"
#include "host/io/volume.h"
#include "tests/support/test_cli.h"

namespace {

namespace fs = std::filesystem;
using namespace tinviz;
using Args = std::vector<std::string>;

// The bounds every refusal must keep (issue 10: "within a few seconds and a few hundred MB").
// The time is generous because the machine is shared: it is a bound against hangs, not a
// speed assertion.
constexpr double kMaxSeconds = 10;
constexpr long kMaxPeakKiB = 400 * 1024;
constexpr double kKillAfterSeconds = 30;

// ---- Running tinviz ---------------------------------------------------------------------

struct ChildRun {
    int exit_code = -1;  // -1 when ended by a signal
    int signal = 0;
    bool killed = false;  // still running after kKillAfterSeconds
    double seconds = 0;
    long peak_kib = 0;  // the child's ru_maxrss
    std::string out, err;
};

std::string commandLine(const Args& args) {
    std::string s = "tinviz";
    for (const auto& a : args) s += " [" + a + "]";
    return s;
}

// Runs tinviz with `args` in `cwd`, TMPDIR=`tmp`, and `env` ("NAME=VALUE") set on top of this
// process's environment. stdout and stderr go to files in `logs`, which must lie outside `cwd`.
ChildRun runTinviz(const Args& args, const fs::path& cwd, const fs::path& tmp, const fs::path& logs,
                   const std::vector<std::string>& env = {}, double kill_after_seconds = kKillAfterSeconds) {
    fs::create_directories(logs);
    const std::string out_path = (logs / "stdout.txt").string(), err_path = (logs / "stderr.txt").string();
    // Everything the child needs is made before fork: it only opens, dups and execs.
    std::vector<std::string> strings{TINVIZ_CLI_PATH};
    strings.insert(strings.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& s : strings) argv.push_back(s.data());
    argv.push_back(nullptr);
    std::vector<std::string> env_strings = env;
    env_strings.push_back("TMPDIR=" + tmp.string());
    const std::string cwd_string = cwd.string();

    const auto start = std::chrono::steady_clock::now();
    const pid_t pid = fork();
    if (pid == 0) {
        const int in = open("/dev/null", O_RDONLY);
        const int out = open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
        const int err = open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
        if (in < 0 || out < 0 || err < 0 || dup2(in, 0) < 0 || dup2(out, 1) < 0 || dup2(err, 2) < 0) _exit(126);
        if (chdir(cwd_string.c_str()) != 0) _exit(126);
        for (auto& e : env_strings) putenv(e.data());
        execv(TINVIZ_CLI_PATH, argv.data());
        _exit(127);
    }
    ChildRun r;
    if (pid < 0) {
        ADD_FAILURE() << "fork failed: " << std::strerror(errno);
        return r;
    }
    int status = 0;
    rusage usage{};
    for (;;) {
        const pid_t done = wait4(pid, &status, WNOHANG, &usage);
        if (done == pid) break;
        if (done < 0 && errno != EINTR) {
            ADD_FAILURE() << "wait4: " << std::strerror(errno);
            return r;
        }
        const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        if (!r.killed && elapsed > kill_after_seconds) {
            kill(pid, SIGKILL);
            r.killed = true;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    r.peak_kib = usage.ru_maxrss;  // kilobytes on Linux
    if (WIFEXITED(status)) r.exit_code = WEXITSTATUS(status);
    if (WIFSIGNALED(status)) r.signal = WTERMSIG(status);
    r.out = test::readFile(out_path);
    r.err = test::readFile(err_path);
    // A sanitizer's report in the child (under ASan its exit code is 1, like a refusal's) goes into
    // the test's own output, where scripts/lsan_tracer_crashes.py and a reader can see it.
    if (r.err.find("Sanitizer") != std::string::npos) std::cerr << commandLine(args) << ": stderr:\n" << r.err;
    return r;
}

// Every path under `dir`, relative to it; folders end in '/'.
std::set<std::string> treeOf(const fs::path& dir) {
    std::set<std::string> tree;
    for (const auto& e : fs::recursive_directory_iterator(dir))
        tree.insert(fs::relative(e.path(), dir).string() + (e.is_directory() ? "/" : ""));
    return tree;
}

std::string difference(const std::set<std::string>& before, const std::set<std::string>& after) {
    std::string s;
    for (const auto& p : after)
        if (!before.count(p)) s += " +" + p;
    for (const auto& p : before)
        if (!after.count(p)) s += " -" + p;
    return s;
}

// One case's folder: its inputs, the working directory and TMPDIR of its runs.
struct CaseDir {
    fs::path dir, tmp, logs;
    std::string str(const std::string& name) const { return (dir / name).string(); }
};

CaseDir caseDir(const std::string& name) {
    CaseDir c;
    const fs::path root = test::scratchDir("bad_input", name);
    c.dir = root / "case";
    c.tmp = c.dir / "tmp";
    c.logs = root / "logs";
    fs::create_directories(c.tmp);
    fs::create_directories(c.logs);
    return c;
}

// Refusals checked by the current test, and the slowest and largest of them.
int g_runs = 0;
double g_worst_seconds = 0;
long g_worst_kib = 0;

// What the message must say: one of these phrases (more than one only where the check that
// answers first depends on the machine, e.g. on its memory).
struct Problem {
    Problem(const char* phrase) : any{phrase} {}
    Problem(std::string phrase) : any{std::move(phrase)} {}
    Problem(std::initializer_list<std::string> phrases) : any(phrases) {}
    bool foundIn(const std::string& text) const {
        return std::any_of(any.begin(), any.end(), [&](const std::string& p) { return text.find(p) != std::string::npos; });
    }
    std::string text() const {
        std::string s;
        for (const auto& p : any) s += (s.empty() ? "\"" : " or \"") + p + "\"";
        return s;
    }
    std::vector<std::string> any;
};

// Runs `args` and asserts a clean refusal: exit status > 0 (not a signal, not a hang), exactly
// one line on stderr holding `what` (the file or field) and `problem`, nothing on stdout, the
// case folder exactly as before (no output, no temporary, nothing in TMPDIR), and the bounds.
void expectRefused(const CaseDir& c, const Args& args, const std::string& what, const Problem& problem,
                   const std::vector<std::string>& env = {}) {
    SCOPED_TRACE(commandLine(args));
    const auto before = treeOf(c.dir);
    const ChildRun r = runTinviz(args, c.dir, c.tmp, c.logs, env);
    ++g_runs;
    g_worst_seconds = std::max(g_worst_seconds, r.seconds);
    g_worst_kib = std::max(g_worst_kib, r.peak_kib);
    EXPECT_FALSE(r.killed) << "still running after " << kKillAfterSeconds << " s: killed";
    EXPECT_EQ(r.signal, 0) << "ended by signal " << r.signal << " (" << strsignal(r.signal) << "); stderr: " << r.err;
    EXPECT_GT(r.exit_code, 0) << "stderr: " << r.err << "stdout: " << r.out;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << "stderr: " << r.err;
    EXPECT_TRUE(r.err.ends_with('\n')) << "stderr: " << r.err;
    EXPECT_NE(r.err.find(what), std::string::npos) << "the message does not name " << what << "; stderr: " << r.err;
    EXPECT_TRUE(problem.foundIn(r.err)) << "expected " << problem.text() << "; stderr: " << r.err;
    EXPECT_EQ(r.out, "") << "stdout of a refused command";
    EXPECT_EQ(difference(before, treeOf(c.dir)), "") << "the refused command changed its folder";
    EXPECT_LE(r.seconds, kMaxSeconds) << "stderr: " << r.err;
    EXPECT_LE(r.peak_kib, kMaxPeakKiB) << "peak resident memory " << r.peak_kib / 1024 << " MiB; stderr: " << r.err;
}

const char* const kBackends[] = {"reference", "opencl"};

// Whether this machine has an OpenCL device (`tinviz devices` succeeds); asked once. Without
// one the opencl runs are skipped, as the other CLI tests skip theirs, and the log says so.
bool haveOpenCl(const CaseDir& c) {
    static const bool have = [&] {
        const bool found = runTinviz({"devices"}, c.dir, c.tmp, c.logs).exit_code == 0;
        if (!found) std::printf("[ corpus   ] no OpenCL device on this machine: the opencl runs are skipped\n");
        return found;
    }();
    return have;
}

// `args` once per backend (`--backend NAME` appended).
void expectRefusedOnBothBackends(const CaseDir& c, const Args& args, const std::string& what,
                                 const Problem& problem, const std::vector<std::string>& env = {}) {
    for (const char* backend : kBackends) {
        if (std::string(backend) == "opencl" && !haveOpenCl(c)) continue;
        Args with = args;
        with.insert(with.end(), {"--backend", backend});
        expectRefused(c, with, what, problem, env);
    }
}

// Every command that reads a stack from `input`: info, histogram, preprocess, and render,
// animate and view on both backends.
void expectEveryCommandRefuses(const CaseDir& c, const Args& input, const std::string& what,
                               const Problem& problem) {
    const auto with = [&](Args head, const Args& tail) {
        head.insert(head.end(), input.begin(), input.end());
        head.insert(head.end(), tail.begin(), tail.end());
        return head;
    };
    expectRefused(c, with({"info"}, {}), what, problem);
    expectRefused(c, with({"info", "--json"}, {}), what, problem);
    expectRefused(c, with({"histogram"}, {"-o", c.str("plots")}), what, problem);
    expectRefusedOnBothBackends(c, with({"preprocess"}, {"--median", "3", "-o", c.str("clean.tif")}), what, problem);
    expectRefusedOnBothBackends(c, with({"render"}, {"--width", "32", "--height", "32", "-o", c.str("out")}), what,
                                problem);
    expectRefusedOnBothBackends(c, with({"animate"}, {"--turntable", "2", "--width", "32", "--height", "32", "-o",
                                                      c.str("frames")}),
                                what, problem);
    expectRefusedOnBothBackends(c, with({"view"}, {"--port", "0"}), what, problem);
}

// ---- Writing inputs ---------------------------------------------------------------------

// A little-endian TIFF built byte by byte, so that it can claim whatever a case needs. Each
// page is one strip (or one tile per entry of `offsets` when `tile` is set); offsets count
// from the start of the pixel data unless `absolute`.
struct Page {
    std::uint32_t width = 4, height = 4;
    std::uint16_t bits = 16, compression = 1;  // 1: none, 8: Deflate
    std::string description;
    std::uint32_t tile = 0;
    std::vector<std::uint32_t> offsets, counts;
    bool absolute = false;
};

class LittleEndian {
public:
    void u16(std::uint32_t v) {
        bytes_.push_back(char(v & 0xff));
        bytes_.push_back(char((v >> 8) & 0xff));
    }
    void u32(std::uint32_t v) {
        u16(v & 0xffff);
        u16(v >> 16);
    }
    std::string& bytes() { return bytes_; }

private:
    std::string bytes_;
};

struct Entry {
    std::uint16_t tag, type;  // 2 ASCII, 3 SHORT, 4 LONG
    std::uint32_t count;
    std::string value;  // little-endian bytes
};

std::vector<Entry> entriesOf(const Page& page, std::uint32_t pixel_start) {
    const auto shortValue = [](std::uint16_t tag, std::uint32_t v) {
        LittleEndian b;
        b.u16(v);
        return Entry{tag, 3, 1, b.bytes()};
    };
    const auto longs = [](std::uint16_t tag, const std::vector<std::uint32_t>& values, std::uint32_t add) {
        LittleEndian b;
        for (std::uint32_t v : values) b.u32(v + add);
        return Entry{tag, 4, std::uint32_t(values.size()), b.bytes()};
    };
    const std::uint32_t add = page.absolute ? 0 : pixel_start;
    std::vector<Entry> e{longs(256, {page.width}, 0), longs(257, {page.height}, 0), shortValue(258, page.bits),
                         shortValue(259, page.compression), shortValue(262, 1)};
    if (!page.description.empty())
        e.push_back({270, 2, std::uint32_t(page.description.size() + 1), page.description + '\0'});
    if (page.tile == 0) e.push_back(longs(273, page.offsets, add));
    e.push_back(shortValue(277, 1));
    if (page.tile == 0) {
        e.push_back(longs(278, {page.height}, 0));
        e.push_back(longs(279, page.counts, 0));
    } else {
        e.push_back(longs(322, {page.tile}, 0));
        e.push_back(longs(323, {page.tile}, 0));
        e.push_back(longs(324, page.offsets, add));
        e.push_back(longs(325, page.counts, 0));
    }
    return e;
}

// Each IFD is followed by its out-of-line values; the pixel data comes after the last.
std::string tiffBytes(const std::vector<Page>& pages, const std::string& pixels) {
    const auto extraSize = [](const std::vector<Entry>& entries) {
        std::uint32_t n = 0;
        for (const Entry& e : entries)
            if (e.value.size() > 4) n += std::uint32_t((e.value.size() + 1) & ~std::size_t(1));
        return n;
    };
    std::uint32_t pixel_start = 8;
    for (const Page& page : pages) {
        const auto entries = entriesOf(page, 0);
        pixel_start += std::uint32_t(2 + 12 * entries.size() + 4) + extraSize(entries);
    }
    LittleEndian file;
    file.bytes() = "II";
    file.u16(42);
    file.u32(8);
    for (std::size_t i = 0; i < pages.size(); ++i) {
        const auto entries = entriesOf(pages[i], pixel_start);
        const std::uint32_t ifd = std::uint32_t(file.bytes().size());
        std::uint32_t extra = ifd + std::uint32_t(2 + 12 * entries.size() + 4);
        const std::uint32_t next = extra + extraSize(entries);
        file.u16(std::uint32_t(entries.size()));
        std::string out_of_line;
        for (const Entry& e : entries) {
            file.u16(e.tag);
            file.u16(e.type);
            file.u32(e.count);
            if (e.value.size() <= 4) {
                file.bytes() += e.value + std::string(4 - e.value.size(), '\0');
            } else {
                file.u32(extra);
                out_of_line += e.value;
                if (e.value.size() % 2) out_of_line += '\0';
                extra += std::uint32_t((e.value.size() + 1) & ~std::size_t(1));
            }
        }
        file.u32(i + 1 < pages.size() ? next : 0);
        file.bytes() += out_of_line;
    }
    EXPECT_EQ(file.bytes().size(), pixel_start);
    return file.bytes() + pixels;
}

void writeBytes(const fs::path& path, const std::string& bytes) {
    std::ofstream(path, std::ios::binary).write(bytes.data(), std::streamsize(bytes.size()));
}

// `count` well-formed 4x4 16-bit pages, back to back in the pixel data, the first described.
std::string wellFormedTiff(int count, const std::string& description, std::uint32_t width = 4,
                           std::uint32_t height = 4) {
    std::vector<Page> pages(static_cast<std::size_t>(count));
    const std::uint32_t bytes = width * height * 2;
    for (int i = 0; i < count; ++i) {
        pages[std::size_t(i)].width = width;
        pages[std::size_t(i)].height = height;
        pages[std::size_t(i)].offsets = {std::uint32_t(i) * bytes};
        pages[std::size_t(i)].counts = {bytes};
    }
    pages[0].description = description;
    std::string pixels(std::size_t(count) * bytes, '\0');
    for (std::size_t i = 0; i < pixels.size(); ++i) pixels[i] = char(i * 7 % 251);
    return tiffBytes(pages, pixels);
}

// A small valid two-channel ImageJ hyperstack, 12x10x6 at 0.5 x 0.5 x 1.5 µm.
Volume smallVolume(int channels, double z_spacing = 1.5) {
    Volume v;
    v.size = {12, 10, 6};
    v.spacing_um = {0.5, 0.5, z_spacing};
    v.sample_type = SampleType::UInt8;
    for (int c = 0; c < channels; ++c) {
        Channel ch;
        ch.voxels.resize(v.voxelCount());
        for (std::size_t i = 0; i < ch.voxels.size(); ++i) ch.voxels[i] = std::uint16_t((i * std::size_t(c + 3)) % 256);
        v.channels.push_back(std::move(ch));
    }
    return v;
}

// An 8-bit grey PNG through libpng's simplified API.
std::string greyPng(int width, int height) {
    std::vector<unsigned char> pixels(std::size_t(width) * std::size_t(height));
    for (std::size_t i = 0; i < pixels.size(); ++i) pixels[i] = static_cast<unsigned char>(i * 13 % 256);
    png_image image{};
    image.version = PNG_IMAGE_VERSION;
    image.width = png_uint_32(width);
    image.height = png_uint_32(height);
    image.format = PNG_FORMAT_GRAY;
    png_alloc_size_t size = 0;
    EXPECT_TRUE(png_image_write_to_memory(&image, nullptr, &size, 0, pixels.data(), 0, nullptr));
    std::string bytes(size, '\0');
    EXPECT_TRUE(png_image_write_to_memory(&image, bytes.data(), &size, 0, pixels.data(), 0, nullptr));
    bytes.resize(size);
    return bytes;
}

// ---- The harness itself -----------------------------------------------------------------

// The checks can fail: a good input renders, and the run's output, time and memory are seen.
TEST(BadInputHarness, SeesWhatARunCreatesAndMeasuresIt) {
    const CaseDir c = caseDir("harness");
    writeImageJHyperstack(smallVolume(2), c.str("ok.tif"));
    for (const char* backend : kBackends) {
        if (std::string(backend) == "opencl" && !haveOpenCl(c)) continue;
        const auto before = treeOf(c.dir);
        const ChildRun r = runTinviz({"render", "ok.tif", "--width", "32", "--height", "32", "--backend", backend, "-o",
                                 std::string("out-") + backend},
                                c.dir, c.tmp, c.logs);
        EXPECT_EQ(r.exit_code, 0) << r.err;
        EXPECT_NE(difference(before, treeOf(c.dir)).find(std::string("+out-") + backend + "/combined.png"),
                  std::string::npos);
        EXPECT_GT(r.seconds, 0.0);
        EXPECT_GT(r.peak_kib, 1024) << "ru_maxrss of a render below 1 MiB: not the child's";
        EXPECT_LE(r.peak_kib, kMaxPeakKiB) << "a good 32x32 render already needs " << r.peak_kib / 1024 << " MiB";
    }
    // A child that does not end (a viewer serving a good stack) is killed and reported as such.
    const ChildRun serving = runTinviz({"view", "ok.tif", "--port", "0", "--backend", "reference"}, c.dir, c.tmp, c.logs,
                                       {}, 2.0);
    EXPECT_TRUE(serving.killed);
    EXPECT_EQ(serving.signal, SIGKILL);
    EXPECT_GE(serving.seconds, 2.0);
    // Exit statuses and messages come through.
    const ChildRun failed = runTinviz({"render", "missing.tif", "-o", "out"}, c.dir, c.tmp, c.logs);
    EXPECT_GT(failed.exit_code, 0);
    EXPECT_NE(failed.err.find("missing.tif"), std::string::npos) << failed.err;
}

// ---- 1. Memory safety: OME TiffData numbers out of range ----------------------------------

TEST(BadInputCorpus, OmeTiffDataOutOfRange) {
    const CaseDir c = caseDir("ome");
    const auto ome = [](const std::string& tiff_data) {
        return "<OME><Image><Pixels DimensionOrder=\"XYZCT\" Type=\"uint16\" SizeX=\"4\" SizeY=\"4\" SizeZ=\"2\" "
               "SizeC=\"2\" SizeT=\"1\" PhysicalSizeX=\"0.5\" PhysicalSizeY=\"0.5\" PhysicalSizeZ=\"1\">" +
               tiff_data + "</Pixels></Image></OME>";
    };
    struct Variant {
        const char* name;
        std::string tiff_data, problem;
    };
    const Variant variants[] = {
        // IFD + PlaneCount past 2^64 (was a heap-buffer-overflow in checkPageFormat).
        {"wrap-ifd.ome.tif", "<TiffData IFD=\"18446744073709551615\" PlaneCount=\"2\"/>",
         "IFD 18446744073709551615 for 2 planes but the file holds 4"},
        {"wrap-count.ome.tif", "<TiffData IFD=\"2\" PlaneCount=\"18446744073709551614\"/>", "the file holds 4"},
        // One page past the end (read the vector's spare capacity: "page 34 has 48830 samples").
        {"past-end.ome.tif", "<TiffData IFD=\"1\" PlaneCount=\"4\"/>", "IFD 1 for 4 planes but the file holds 4"},
        {"first-c.ome.tif", "<TiffData IFD=\"0\" FirstC=\"9\" PlaneCount=\"1\"/>",
         "FirstC/FirstZ/FirstT = 9/0/0 lies outside"},
        {"first-z.ome.tif", "<TiffData IFD=\"0\" FirstZ=\"18446744073709551615\" PlaneCount=\"1\"/>", "lies outside"},
    };
    for (const Variant& v : variants) writeBytes(c.dir / v.name, wellFormedTiff(4, ome(v.tiff_data)));
    // The same file with sane TiffData loads: the refusals are the numbers'.
    writeBytes(c.dir / "good.ome.tif", wellFormedTiff(4, ome("<TiffData IFD=\"0\" PlaneCount=\"4\"/>")));
    const ChildRun good = runTinviz({"info", "good.ome.tif"}, c.dir, c.tmp, c.logs);
    ASSERT_EQ(good.exit_code, 0) << good.err;

    for (const Variant& v : variants) {
        SCOPED_TRACE(v.name);
        expectEveryCommandRefuses(c, {v.name}, v.name, v.problem);
    }
}

// ---- 2. Allocation before validation: strips the file does not hold -----------------------

TEST(BadInputCorpus, SectionsTheFileCannotHold) {
    const CaseDir c = caseDir("strips");
    // 2 pages of 65535x65535 16-bit (17 GB) declared by a file of a few hundred bytes.
    {
        std::vector<Page> pages(2);
        for (std::uint32_t i = 0; i < 2; ++i) {
            pages[i].width = pages[i].height = 65535;
            pages[i].offsets = {i * 64};
            pages[i].counts = {64};
        }
        writeBytes(c.dir / "tiny-huge.tif", tiffBytes(pages, std::string(128, '\7')));
        ASSERT_LT(fs::file_size(c.dir / "tiny-huge.tif"), 400u);
    }
    // 64 Deflate pages of 4096x4096 16-bit (2 GiB) from 10 bytes each: a file under 8 KB.
    {
        std::vector<Page> pages(64);
        for (std::uint32_t i = 0; i < 64; ++i) {
            pages[i].width = pages[i].height = 4096;
            pages[i].compression = 8;
            pages[i].offsets = {i * 10};
            pages[i].counts = {10};
        }
        writeBytes(c.dir / "deflate-4096.tif", tiffBytes(pages, std::string(640, '\1')));
        ASSERT_LT(fs::file_size(c.dir / "deflate-4096.tif"), 8192u);
    }
    // StripOffsets 0 on every page: would read the file's header as image data.
    {
        std::vector<Page> pages(4);
        for (Page& p : pages) {
            p.offsets = {0};
            p.counts = {32};
            p.absolute = true;
        }
        writeBytes(c.dir / "offset0.tif", tiffBytes(pages, std::string(128, '\7')));
    }
    // A strip that starts past the end of the file, and a compressed one that runs past it.
    // (An uncompressed single strip that claims too many bytes is not refused: libtiff takes
    // its size from the page, and the bytes the page needs are in the file.)
    {
        std::vector<Page> pages(4);
        for (std::uint32_t i = 0; i < 4; ++i) {
            pages[i].offsets = {i * 32};
            pages[i].counts = {32};
        }
        pages[2].offsets = {100000};
        writeBytes(c.dir / "past-eof.tif", tiffBytes(pages, std::string(128, '\7')));
        pages[2].offsets = {64};
        pages[2].counts = {5000};
        pages[2].compression = 8;
        writeBytes(c.dir / "runs-past-eof.tif", tiffBytes(pages, std::string(128, '\7')));
    }
    // Two 32×32 pages of four 16×16 tiles each, stored one after the other.
    const auto tiledPages = [] {
        std::vector<Page> pages(2);
        for (std::uint32_t i = 0; i < 2; ++i) {
            pages[i].width = pages[i].height = 32;
            pages[i].tile = 16;
            for (std::uint32_t t = 0; t < 4; ++t) {
                pages[i].offsets.push_back((i * 4 + t) * 512);
                pages[i].counts.push_back(512);
            }
        }
        return pages;
    };
    // Tiled pages whose second tile lies past the end of the file.
    {
        std::vector<Page> pages = tiledPages();
        pages[1].offsets[1] = 1u << 30;
        writeBytes(c.dir / "tile-past-eof.tif", tiffBytes(pages, std::string(8 * 512, '\7')));
    }
    // The tiled layout itself is sound: without the bad offset the file loads.
    {
        const std::vector<Page> pages = tiledPages();
        writeBytes(c.dir / "tiles.tif", tiffBytes(pages, std::string(8 * 512, '\7')));
        const ChildRun good = runTinviz({"info", "--spacing", "1,1,1", "tiles.tif"}, c.dir, c.tmp, c.logs);
        ASSERT_EQ(good.exit_code, 0) << good.err;
    }

    const std::string tiny = c.str("tiny-huge.tif"), deflate = c.str("deflate-4096.tif");
    // The spacing is given so that no warning about a missing calibration adds a line.
    for (const auto& [file, problem] : std::vector<std::pair<std::string, Problem>>{
             // Refused as more than half of this machine's memory, or (with more than 32 GiB)
             // as more than its 64 bytes of strips can hold.
             {"tiny-huge.tif", {"too large: 65535x65535x2 voxels x 1 channel need 16.00 GiB, more than the",
                                "cannot come from its 64 bytes of image data"}},
             {"deflate-4096.tif", "cannot come from its 10 bytes of image data"},
             {"offset0.tif", "page 1: strip 0 has offset 0"},
             {"past-eof.tif", "page 3: strip 0 (32 bytes at offset"},
             {"runs-past-eof.tif", "page 3: strip 0 (5000 bytes at offset"},
             {"tile-past-eof.tif", "page 2: tile 1 (512 bytes at offset"}}) {
        SCOPED_TRACE(file);
        expectEveryCommandRefuses(c, {"--spacing", "1,1,1", file}, file, problem);
    }
}

// ---- 3. Unbounded work --------------------------------------------------------------------

TEST(BadInputCorpus, SpacingOutsideTheMicroscopesRange) {
    const CaseDir c = caseDir("spacing");
    writeImageJHyperstack(smallVolume(2), c.str("ok.tif"));
    writeImageJHyperstack(smallVolume(2, 1e-30), c.str("thin.tif"));
    writeImageJHyperstack(smallVolume(2, 1e308), c.str("thick.tif"));
    ASSERT_NE(test::readFile(c.dir / "thin.tif").find("spacing=1e-30\n"), std::string::npos);
    ASSERT_NE(test::readFile(c.dir / "thick.tif").find("spacing=1e+308\n"), std::string::npos);
    expectEveryCommandRefuses(c, {"--spacing", "1e-30,1,1", "ok.tif"}, "--spacing",
                              "voxel spacing 1e-30 µm along x is outside [0.0001, 10000] µm");
    expectEveryCommandRefuses(c, {"--spacing", "1,1,1e308", "ok.tif"}, "--spacing", "voxel spacing 1e+308 µm along z is outside [0.0001, 10000] µm");
    for (const char* file : {"thin.tif", "thick.tif"}) {
        SCOPED_TRACE(file);
        expectEveryCommandRefuses(c, {file}, file, "along z is outside [0.0001, 10000] µm");
    }
}

TEST(BadInputCorpus, StepsFarBelowTheVoxels) {
    const CaseDir c = caseDir("step");
    writeImageJHyperstack(smallVolume(2), c.str("ok.tif"));
    std::ofstream(c.dir / "step.json") << R"({"render": {"step_um": 1e-6}})";
    const std::string problem = "is below the smallest voxel spacing / 64 (0.0078125 µm)";
    expectRefusedOnBothBackends(c, {"render", "ok.tif", "--step", "1e-9", "-o", c.str("out")}, "render.step_um",
                                "1e-09 µm " + problem);
    for (const char* command : {"render", "animate"}) {
        Args args{command, "ok.tif", "--scene", "step.json", "-o", c.str("out")};
        if (std::string(command) == "animate") args.insert(args.end(), {"--turntable", "2"});
        expectRefusedOnBothBackends(c, args, "render.step_um", "1e-06 µm " + problem);
    }
    expectRefusedOnBothBackends(c, {"view", "ok.tif", "--scene", "step.json", "--port", "0"}, "render.step_um",
                                "1e-06 µm " + problem);
}

TEST(BadInputCorpus, BezierCurveOfTenThousandPoints) {
    const CaseDir c = caseDir("bezier");
    writeImageJHyperstack(smallVolume(2), c.str("ok.tif"));
    std::string points;
    for (int i = 0; i < 10000; ++i) points += (i ? ", [" : "[") + std::to_string(i % 256) + ", 0.5]";
    std::ofstream(c.dir / "bezier.json") << R"({"channels": [{"transfer": {"bezier": [)" << points << "]}}]}";
    const std::string what = "channels[0].transfer.bezier", problem = "10000 control points: at most 256 are allowed";
    expectRefusedOnBothBackends(c, {"render", "ok.tif", "--scene", "bezier.json", "-o", c.str("out")}, what, problem);
    expectRefusedOnBothBackends(c, {"animate", "ok.tif", "--scene", "bezier.json", "--turntable", "2", "-o",
                                    c.str("frames")},
                                what, problem);
    expectRefusedOnBothBackends(c, {"view", "ok.tif", "--scene", "bezier.json", "--port", "0"}, what, problem);
    expectRefused(c, {"histogram", "ok.tif", "--scene", "bezier.json", "-o", c.str("plots")}, what, problem);
}

TEST(BadInputCorpus, KeyFramesBeyondAMillionFrames) {
    const CaseDir c = caseDir("frames");
    writeImageJHyperstack(smallVolume(2), c.str("ok.tif"));
    const std::string first = R"({"frame": 0, "eye": [3, 2.5, -30], "look_at": [3, 2.5, 4]})";
    std::ofstream(c.dir / "far.json") << R"({"keyframes": [)" << first
                                      << R"(, {"frame": 1e9, "eye": [3, 2.5, -20], "look_at": [3, 2.5, 4]}]})";
    // time × fps = 1e18 overflowed int: "0 frames rendered (-2147483647 skipped as complete)", exit 0.
    std::ofstream(c.dir / "time.json")
        << R"({"fps": 1e9, "keyframes": [{"time": 0, "eye": [3, 2.5, -30], "look_at": [3, 2.5, 4]},)"
        << R"( {"time": 1e9, "eye": [3, 2.5, -20], "look_at": [3, 2.5, 4]}]})";
    const Args tail{"--width", "16", "--height", "16", "-o", c.str("frames")};
    Args far{"animate", "ok.tif", "--path", "far.json"}, by_time{"animate", "ok.tif", "--path", "time.json"};
    far.insert(far.end(), tail.begin(), tail.end());
    by_time.insert(by_time.end(), tail.begin(), tail.end());
    expectRefusedOnBothBackends(c, far, "far.json: key frame 1",
                                "frame 1e+09 is beyond the last frame a path may have, 999999");
    expectRefusedOnBothBackends(c, by_time, "time.json: key frame 1",
                                "frame 1e+18 (time × fps) is beyond the last frame a path may have, 999999");
}

TEST(BadInputCorpus, ImagesTooLargeForMemory) {
    const CaseDir c = caseDir("image-size");
    writeImageJHyperstack(smallVolume(2), c.str("ok.tif"));
    std::ofstream(c.dir / "size.json") << R"({"render": {"width": 16384, "height": 16384}})";
    const std::string what = "render.width × height",
                      problem = "16384×16384 with 2 channels needs 9.0 GiB of images; the limit is 2 GiB";
    expectRefusedOnBothBackends(c, {"render", "ok.tif", "--width", "16384", "--height", "16384", "-o", c.str("out")},
                                what, problem);
    expectRefusedOnBothBackends(c, {"render", "ok.tif", "--scene", "size.json", "-o", c.str("out")}, what, problem);
    expectRefusedOnBothBackends(c, {"animate", "ok.tif", "--turntable", "2", "--width", "16384", "--height", "16384",
                                    "-o", c.str("frames")},
                                what, problem);
    expectRefusedOnBothBackends(c, {"view", "ok.tif", "--scene", "size.json", "--port", "0"}, what, problem);
}

// ---- 4. Messages --------------------------------------------------------------------------

TEST(BadInputCorpus, PathSettingsThatNameNoChannel) {
    const CaseDir c = caseDir("settings");
    writeImageJHyperstack(smallVolume(2), c.str("ok.tif"));
    for (const char* name : {"opacity.x", "opacity.1abc", "opacity.2", "opacity.", "brightness.0"}) {
        SCOPED_TRACE(name);
        std::ofstream(c.dir / "path.json")
            << R"({"keyframes": [{"frame": 0, "eye": [3, 2.5, -30], "look_at": [3, 2.5, 4], "settings": {")" << name
            << R"(": 0.5}}, {"frame": 2, "eye": [3, 2.5, -20], "look_at": [3, 2.5, 4]}]})";
        expectRefusedOnBothBackends(c, {"animate", "ok.tif", "--path", "path.json", "-o", c.str("frames")},
                                    std::string("path.json: setting \"") + name + "\"",
                                    "expected opacity.<channel>, the channel a number from 0 to 1");
    }
}

TEST(BadInputCorpus, NineChannelsAndBackgroundsOutsideTheUnitCube) {
    const CaseDir c = caseDir("channels-background");
    writeImageJHyperstack(smallVolume(5), c.str("five.tif"));
    writeImageJHyperstack(smallVolume(4), c.str("four.tif"));
    writeImageJHyperstack(smallVolume(2), c.str("ok.tif"));
    const std::string nine = "four.tif (4 channels): 9 channels in all; at most 8 can be rendered together";
    expectRefusedOnBothBackends(c, {"render", "five.tif", "four.tif", "-o", c.str("out")}, "four.tif", nine);
    expectRefusedOnBothBackends(c, {"animate", "five.tif", "four.tif", "--turntable", "2", "-o", c.str("frames")},
                                "four.tif", nine);
    expectRefusedOnBothBackends(c, {"view", "five.tif", "four.tif", "--port", "0"}, "four.tif", nine);
    expectRefusedOnBothBackends(c, {"render", "ok.tif", "--background", "5,5,5", "-o", c.str("out")},
                                "--background 5,5,5", "each of R, G, B must be in [0, 1]");
    std::ofstream(c.dir / "background.json") << R"({"background": [5, 5, 5]})";
    expectRefusedOnBothBackends(c, {"render", "ok.tif", "--scene", "background.json", "-o", c.str("out")},
                                "background.json: background", "element 0 = 5 is outside [0, 1]");
}

TEST(BadInputCorpus, CorruptPngInASectionFolder) {
    const CaseDir c = caseDir("png");
    const std::string good = greyPng(8, 8);
    ASSERT_GT(good.size(), 40u);
    const auto idat = good.find("IDAT");
    ASSERT_NE(idat, std::string::npos);
    const std::uint32_t idat_length = std::uint32_t(std::uint8_t(good[idat - 2])) << 8 | std::uint8_t(good[idat - 1]);
    ASSERT_LT(idat + 4 + idat_length + 4, good.size());
    std::string data = good;  // a byte of the zlib stream changed
    data[idat + 6] = char(data[idat + 6] ^ 0x55);
    std::string crc = good;  // the data intact, its CRC wrong
    crc[idat + 4 + idat_length] = char(crc[idat + 4 + idat_length] ^ 0x55);
    struct Variant {
        const char* folder;
        std::string bytes;
        std::string problem;
    };
    const Variant variants[] = {{"text", "this is not a PNG\n", "not a readable image"},
                                {"header-only", good.substr(0, 8), "not a readable image"},
                                {"truncated", good.substr(0, good.size() / 2), "not a readable image"},
                                {"bad-data", data, "truncated or corrupt image: IDAT: invalid block type"},
                                {"bad-crc", crc, "IDAT: CRC error"}};
    for (const Variant& v : variants) {
        fs::create_directories(c.dir / v.folder);
        for (const char* name : {"s01.png", "s02.png", "s04.png"}) writeBytes(c.dir / v.folder / name, good);
        writeBytes(c.dir / v.folder / "s03.png", v.bytes);
    }
    // A folder of good sections loads.
    fs::create_directories(c.dir / "good");
    for (const char* name : {"s01.png", "s02.png", "s03.png"}) writeBytes(c.dir / "good" / name, good);
    const ChildRun ok = runTinviz({"info", "--spacing", "1,1,1", "good"}, c.dir, c.tmp, c.logs);
    ASSERT_EQ(ok.exit_code, 0) << ok.err;
    for (const Variant& v : variants) {
        SCOPED_TRACE(v.folder);
        // libpng once printed its own line ahead of tinviz's.
        expectEveryCommandRefuses(c, {"--spacing", "1,1,1", v.folder}, std::string(v.folder) + "/s03.png", v.problem);
    }
}

// An OME-Zarr store (docs/ome-zarr.md) whose metadata or chunks lie: a volume declared far
// past memory in a few bytes, a corrupt zlib chunk, an unknown compressor, broken JSON.
TEST(BadInputCorpus, OmeZarrStoresThatLie) {
    const CaseDir c = caseDir("zarr");
    const auto store = [&](const std::string& name, const std::string& zarray, const std::string& chunk,
                           const std::string& zattrs = "") {
        fs::create_directories(c.dir / name / "0");
        writeBytes(c.dir / name / ".zgroup", R"({"zarr_format": 2})");
        writeBytes(c.dir / name / ".zattrs",
                   zattrs.empty() ? R"({"multiscales": [{"version": "0.4", "axes": [{"name": "z", "type": "space"},
                       {"name": "y", "type": "space"}, {"name": "x", "type": "space"}],
                       "datasets": [{"path": "0", "coordinateTransformations": [{"type": "scale", "scale": [1, 1, 1]}]}]}]})"
                                  : zattrs);
        writeBytes(c.dir / name / "0" / ".zarray", zarray);
        writeBytes(c.dir / name / "0" / "0.0.0", chunk);
    };
    const auto zarray = [](const std::string& shape, const std::string& compressor) {
        return R"({"zarr_format": 2, "shape": )" + shape + R"(, "chunks": [4, 4, 4], "dtype": "|u1", "compressor": )" +
               compressor + R"(, "fill_value": 0, "order": "C", "filters": null})";
    };
    store("good.zarr", zarray("[4, 4, 4]", "null"), std::string(64, '\x05'));
    store("huge.zarr", zarray("[65536, 65536, 65536]", "null"), std::string(64, '\x05'));
    store("corrupt.zarr", zarray("[4, 4, 4]", R"({"id": "zlib", "level": 1})"), "this is not zlib");
    store("lzma.zarr", zarray("[4, 4, 4]", R"({"id": "lzma"})"), std::string(64, '\x05'));
    store("json.zarr", zarray("[4, 4, 4]", "null"), std::string(64, '\x05'), R"({"multiscales": [)");
    // The same store with sane numbers loads.
    const ChildRun ok = runTinviz({"info", "good.zarr"}, c.dir, c.tmp, c.logs);
    ASSERT_EQ(ok.exit_code, 0) << ok.err;
    EXPECT_NE(ok.out.find("ome-zarr"), std::string::npos) << ok.out;
    expectEveryCommandRefuses(c, {"huge.zarr"}, "huge.zarr", "too large");
    expectEveryCommandRefuses(c, {"corrupt.zarr"}, "corrupt.zarr: level \"0\": chunk 0.0.0", "truncated or corrupt zlib data");
    expectEveryCommandRefuses(c, {"lzma.zarr"}, "lzma.zarr: level \"0\": .zarray", "unsupported compressor \"lzma\"");
    expectEveryCommandRefuses(c, {"json.zarr"}, "json.zarr", ".zattrs is not valid JSON");
}

// ---- 6. No shell: a movie path with a quote -------------------------------------------------

TEST(BadInputCorpus, MoviePathsWithQuotesRunNoShell) {
    const CaseDir c = caseDir("movie");
    writeImageJHyperstack(smallVolume(2), c.str("ok.tif"));
    // Through a shell these names would run `touch pwned` in the working directory (the case
    // folder, whose contents are checked); with an argument vector they are only names.
    const std::string quoted = "it's; touch pwned; '.mp4";
    const Args head{"animate", "ok.tif", "--turntable", "2", "--width", "16", "--height", "16", "-o", c.str("frames")};
    // A folder that does not exist: refused before any frame is rendered.
    Args missing = head;
    missing.insert(missing.end(), {"--movie", c.str("no-such-folder/") + quoted});
    expectRefusedOnBothBackends(c, missing, "no-such-folder/" + quoted, "folder");
    // ffmpeg not on PATH: also said before rendering, not after the frames.
    Args mp4 = head;
    mp4.insert(mp4.end(), {"--movie", c.str(quoted)});
    expectRefusedOnBothBackends(c, mp4, quoted, "ffmpeg is not installed", {"PATH=" + c.tmp.string()});
    EXPECT_FALSE(fs::exists(c.dir / "pwned"));
}

// ---- 7. What real tools write: a tifffile shape that contradicts the pages -----------------

TEST(BadInputCorpus, TifffileShapeThatContradictsThePages) {
    const CaseDir c = caseDir("tifffile");
    // tifffile.imwrite(path, czyx) stores {"shape": [C, Z, Y, X]}; these files do not hold it.
    writeBytes(c.dir / "short.tif", wellFormedTiff(5, R"({"shape": [2, 3, 4, 4]})"));
    writeBytes(c.dir / "long.tif", wellFormedTiff(8, R"({"shape": [2, 3, 4, 4]})"));
    writeBytes(c.dir / "yx.tif", wellFormedTiff(6, R"({"shape": [2, 3, 9, 9]})"));
    writeBytes(c.dir / "huge.tif", wellFormedTiff(6, R"({"shape": [4294967296, 4294967296, 4, 4]})"));
    writeBytes(c.dir / "good.tif", wellFormedTiff(6, R"({"shape": [2, 3, 4, 4]})"));
    const ChildRun good = runTinviz({"info", "--json", "--spacing", "1,1,1", "good.tif"}, c.dir, c.tmp, c.logs);
    ASSERT_EQ(good.exit_code, 0) << good.err;
    EXPECT_NE(good.out.find("\"channels\": 2,"), std::string::npos) << good.out;
    for (const auto& [file, problem] : std::vector<std::pair<std::string, Problem>>{
             {"short.tif", "the tifffile shape promises 6 pages (C=2, Z=3"},
             {"long.tif", "the tifffile shape promises 6 pages (C=2, Z=3"},
             {"yx.tif", "ends in 9x9 (Y, X) but page 1 is 4x4"},
             {"huge.tif", "tifffile shape [4294967296,4294967296,4,4]: expected 2 to 6 whole numbers up to 65536"}}) {
        SCOPED_TRACE(file);
        expectEveryCommandRefuses(c, {"--spacing", "1,1,1", file}, file, problem);
    }
}

// The corpus is what the issue asks for only if every case ran: a count per test process,
// printed so that a run's log shows it.
class CountRuns : public testing::EmptyTestEventListener {
    void OnTestEnd(const testing::TestInfo& info) override {
        if (g_runs > 0)
            std::printf("[ corpus   ] %s: %d refusals checked, the slowest %.2f s, the largest %ld MiB\n", info.name(),
                        g_runs, g_worst_seconds, g_worst_kib / 1024);
        g_runs = 0;
        g_worst_seconds = 0;
        g_worst_kib = 0;
    }
};
[[maybe_unused]] const bool kListening = [] {
    testing::UnitTest::GetInstance()->listeners().Append(new CountRuns);
    return true;
}();

}  // namespace
