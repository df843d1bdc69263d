// Calibration file: exact round trip, atomic save without leftovers, the backup rule, corrupt and truncated
// files refused, fallback to the backup, applying stored edges to a scene.
#include <dirent.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "surgnav/core/calibration_file.h"
#include "surgnav/core/errors.h"
#include "surgnav/core/rotation.h"

using namespace surgnav;

namespace {

class TempDir {
 public:
  TempDir() {
    char templ[] = "/tmp/surgnav_calib_test_XXXXXX";
    const char* d = ::mkdtemp(templ);
    if (!d) throw std::runtime_error("mkdtemp failed");
    path_ = d;
  }
  ~TempDir() {
    for (const auto& f : files()) ::unlink((path_ + "/" + f).c_str());
    ::rmdir((path_ + "/sub").c_str());
    for (const auto& f : files()) ::unlink((path_ + "/" + f).c_str());
    ::rmdir(path_.c_str());
  }
  const std::string& path() const { return path_; }
  std::vector<std::string> files() const { return listDir(path_); }
  static std::vector<std::string> listDir(const std::string& dir) {
    std::vector<std::string> out;
    if (DIR* d = ::opendir(dir.c_str())) {
      while (dirent* e = ::readdir(d)) {
        const std::string n = e->d_name;
        if (n != "." && n != "..") out.push_back(n);
      }
      ::closedir(d);
    }
    std::sort(out.begin(), out.end());
    return out;
  }

 private:
  std::string path_;
};

std::string readAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void writeAll(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
}

/// A random-looking but deterministic SPD 6x6 covariance (message convention).
Mat6 someCovariance(double scale) {
  Mat6 A;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) A(r, c) = std::sin(1.3 * r + 0.7 * c + scale) * 1e-3;
  return A * A.transpose() + 1e-9 * Mat6::Identity();
}

StaticEdge entry(const std::string& parent, const std::string& child, double seed) {
  StaticEdge e = StaticEdge::measured(parent, child, expSO3(Vec3(0.3 * seed, -0.2, 1.1 + seed)),
                                      Vec3(0.0123456789012345 * seed, -0.1600000000000001, 1e-7 / 3.0),
                                      someCovariance(seed));
  e.provenance.date = "2024-05-01T12:00:00Z";
  e.provenance.method = "pivot";
  e.provenance.samples = 412;
  e.provenance.residual = 3.1e-4 * seed;
  e.provenance.note = "note: with \"quotes\" # and a hash";
  return e;
}

CalibrationData sampleData(double seed = 1.0) {
  CalibrationData d;
  d.entries.push_back(entry("pointer", "pointer_tip", seed));
  StaticEdge ct = entry("patient_ref", "ct", seed + 0.5);
  ct.provenance.method = "paired_point";
  ct.bounds = Vec6(0.001, 0.002, 0.003, 0.01, 0.02, 0.03);
  d.entries.push_back(ct);
  return d;
}

void expectEntriesEqual(const CalibrationData& a, const CalibrationData& b, double tol) {
  ASSERT_EQ(a.entries.size(), b.entries.size());
  for (size_t i = 0; i < a.entries.size(); ++i) {
    const auto& x = a.entries[i];
    const auto& y = b.entries[i];
    EXPECT_EQ(x.parent, y.parent);
    EXPECT_EQ(x.child, y.child);
    EXPECT_LE((x.rotation() - y.rotation()).cwiseAbs().maxCoeff(), tol);
    EXPECT_LE((x.translation() - y.translation()).cwiseAbs().maxCoeff(), tol);
    EXPECT_LE((x.covariance() - y.covariance()).cwiseAbs().maxCoeff(), tol);
    ASSERT_EQ(x.bounds.has_value(), y.bounds.has_value());
    if (x.bounds) {
      EXPECT_LE((*x.bounds - *y.bounds).cwiseAbs().maxCoeff(), tol);
    }
    EXPECT_EQ(x.provenance.date, y.provenance.date);
    EXPECT_EQ(x.provenance.method, y.provenance.method);
    EXPECT_EQ(x.provenance.samples, y.provenance.samples);
    EXPECT_LE(std::abs(x.provenance.residual - y.provenance.residual), tol);
    EXPECT_EQ(x.provenance.note, y.provenance.note);
  }
}

void expectRefused(const std::string& text, std::initializer_list<std::string> parts) {
  try {
    parseCalibration(text, "calibration file 'x.yaml'");
    FAIL() << "accepted:\n" << text;
  } catch (const ConfigError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("calibration file 'x.yaml'"), std::string::npos) << msg;
    for (const auto& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "'" << p << "' not in: " << msg;
  }
}

/// Replaces the first occurrence of `from` and sets the checksum line to `none`, so that only the content
/// check applies.
std::string edited(std::string text, const std::string& from, const std::string& to) {
  const auto p = text.find(from);
  EXPECT_NE(p, std::string::npos) << from;
  if (p != std::string::npos) text.replace(p, from.size(), to);
  const auto c = text.rfind("checksum:");
  return text.substr(0, c) + "checksum: none\n";
}

}  // namespace

TEST(CalibrationFile, Crc32KnownValue) { EXPECT_EQ(crc32("123456789"), 0xCBF43926u); }

TEST(CalibrationFile, RoundTripIsExact) {
  TempDir dir;
  const std::string path = dir.path() + "/calibration.yaml";
  const CalibrationData data = sampleData();
  const CalibrationSaveResult r = saveCalibrationFile(path, data);
  EXPECT_FALSE(r.backup_updated);
  EXPECT_FALSE(r.previous_corrupt);
  const CalibrationData back = loadCalibrationFile(path);
  expectEntriesEqual(data, back, 1e-12);
  EXPECT_EQ(back.version, 1);  // no relations: version 1, readable by builds before consistency checks
  EXPECT_EQ(back.saved, r.saved);
  EXPECT_EQ(back.saved.size(), 20u);  // YYYY-MM-DDTHH:MM:SSZ
  // A second text round trip keeps the values (the rotation goes through a quaternion: last-bit noise only).
  expectEntriesEqual(data, parseCalibration(serializeCalibration(back), "again"), 1e-15);
}

TEST(CalibrationFile, EmptyDataRoundTrips) {
  TempDir dir;
  const std::string path = dir.path() + "/c.yaml";
  saveCalibrationFile(path, CalibrationData());
  EXPECT_TRUE(loadCalibrationFile(path).entries.empty());
}

TEST(CalibrationFile, AtomicSaveLeavesNoTempFiles) {
  TempDir dir;
  const std::string path = dir.path() + "/calibration.yaml";
  // Seven saves: the file and the last five good previous files (kCalibrationBackups), no temp files.
  for (int i = 0; i < 7; ++i) saveCalibrationFile(path, sampleData(1.0 + i));
  EXPECT_EQ(dir.files(), (std::vector<std::string>{"calibration.yaml", "calibration.yaml.bak", "calibration.yaml.bak.2",
                                                   "calibration.yaml.bak.3", "calibration.yaml.bak.4",
                                                   "calibration.yaml.bak.5"}));
  // Newest first: .bak holds the sixth save, .bak.5 the second.
  expectEntriesEqual(sampleData(6.0), loadCalibrationFile(calibrationBackupPath(path, 1)), 1e-12);
  expectEntriesEqual(sampleData(2.0), loadCalibrationFile(calibrationBackupPath(path, 5)), 1e-12);
}

TEST(CalibrationFile, CreatesMissingDirectories) {
  TempDir dir;
  const std::string path = dir.path() + "/sub/calibration.yaml";
  saveCalibrationFile(path, sampleData());
  expectEntriesEqual(sampleData(), loadCalibrationFile(path), 1e-12);
  ::unlink(path.c_str());
}

TEST(CalibrationFile, RepeatedSavesKeepThePreviousGoodFileAsBackup) {
  TempDir dir;
  const std::string path = dir.path() + "/calibration.yaml";
  const std::string bak = calibrationBackupPath(path);
  saveCalibrationFile(path, sampleData(1.0));
  EXPECT_EQ(::access(bak.c_str(), F_OK), -1);  // nothing to back up on the first save
  for (int i = 2; i <= 5; ++i) {
    const std::string before = readAll(path);
    const CalibrationSaveResult r = saveCalibrationFile(path, sampleData(i));
    EXPECT_TRUE(r.backup_updated);
    EXPECT_EQ(readAll(bak), before) << "save " << i;  // exactly the previous file
    expectEntriesEqual(sampleData(i), loadCalibrationFile(path), 1e-12);
    expectEntriesEqual(sampleData(i - 1), loadCalibrationFile(bak), 1e-12);
  }
}

TEST(CalibrationFile, SavesThatChangeNothingDoNotRotateTheBackups) {
  // save_calibration five times in a row must not push the last real change out of the five backups.
  TempDir dir;
  const std::string path = dir.path() + "/calibration.yaml";
  for (int i = 1; i <= 3; ++i) saveCalibrationFile(path, sampleData(i));  // .bak = data 2, .bak.2 = data 1
  const std::string bak1 = readAll(calibrationBackupPath(path, 1)), bak2 = readAll(calibrationBackupPath(path, 2));
  for (int k = 0; k < 6; ++k) {
    const CalibrationSaveResult r = saveCalibrationFile(path, sampleData(3));
    EXPECT_FALSE(r.backup_updated) << "no-op save " << k;
  }
  EXPECT_EQ(readAll(calibrationBackupPath(path, 1)), bak1);
  EXPECT_EQ(readAll(calibrationBackupPath(path, 2)), bak2);
  EXPECT_EQ(::access(calibrationBackupPath(path, 3).c_str(), F_OK), -1);
  expectEntriesEqual(sampleData(2), loadCalibrationFile(calibrationBackupPath(path, 1)), 1e-12);
  // A real change rotates again.
  EXPECT_TRUE(saveCalibrationFile(path, sampleData(4)).backup_updated);
  expectEntriesEqual(sampleData(3), loadCalibrationFile(calibrationBackupPath(path, 1)), 1e-12);
}

TEST(CalibrationFile, CorruptMainIsRefusedAndTheBackupSurvivesAndLoads) {
  TempDir dir;
  const std::string path = dir.path() + "/calibration.yaml";
  const std::string bak = calibrationBackupPath(path);
  saveCalibrationFile(path, sampleData(1.0));
  saveCalibrationFile(path, sampleData(2.0));  // bak = data 1
  const std::string good_bak = readAll(bak);

  // Flip one digit in the main file.
  std::string text = readAll(path);
  const auto p = text.find("0.0");
  ASSERT_NE(p, std::string::npos);
  text[p + 2] = text[p + 2] == '9' ? '8' : '9';
  writeAll(path, text);
  try {
    loadCalibrationFile(path);
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("checksum mismatch"), std::string::npos) << e.what();
  }

  const CalibrationLoadResult fb = loadCalibrationWithFallback(path);
  EXPECT_EQ(fb.source, CalibrationSource::Backup);
  EXPECT_EQ(fb.path_used, bak);
  EXPECT_NE(fb.main_error.find("checksum mismatch"), std::string::npos);
  expectEntriesEqual(sampleData(1.0), fb.data, 1e-12);

  // Saving over the corrupt main keeps the good backup and moves the corrupt file aside.
  const CalibrationSaveResult r = saveCalibrationFile(path, sampleData(3.0));
  EXPECT_FALSE(r.backup_updated);
  EXPECT_TRUE(r.previous_corrupt);
  EXPECT_EQ(r.corrupt_path, calibrationCorruptPath(path));
  EXPECT_EQ(readAll(bak), good_bak);
  EXPECT_EQ(readAll(calibrationCorruptPath(path)), text);
  expectEntriesEqual(sampleData(3.0), loadCalibrationFile(path), 1e-12);
  const CalibrationLoadResult ok = loadCalibrationWithFallback(path);
  EXPECT_EQ(ok.source, CalibrationSource::Main);
  EXPECT_TRUE(ok.main_error.empty());
}

TEST(CalibrationFile, TruncatedFileIsRefusedAtEveryLength) {
  const std::string text = serializeCalibration(sampleData());
  // Every proper prefix is refused (the checksum line is last and covers the rest).
  for (size_t n = 0; n < text.size() - 1; n += 7) {
    EXPECT_THROW(parseCalibration(text.substr(0, n), "calibration file 'x.yaml'"), ConfigError) << n;
  }
  expectRefused(text.substr(0, text.size() / 2), {"no checksum line", "truncated"});
  // The full text and the text without its final newline are accepted.
  EXPECT_NO_THROW(parseCalibration(text, "x"));
  EXPECT_NO_THROW(parseCalibration(text.substr(0, text.size() - 1), "x"));
}

TEST(CalibrationFile, TruncatedMainFallsBackToBackup) {
  TempDir dir;
  const std::string path = dir.path() + "/calibration.yaml";
  saveCalibrationFile(path, sampleData(1.0));
  saveCalibrationFile(path, sampleData(2.0));
  const std::string text = readAll(path);
  writeAll(path, text.substr(0, text.size() / 3));
  const CalibrationLoadResult fb = loadCalibrationWithFallback(path);
  EXPECT_EQ(fb.source, CalibrationSource::Backup);
  EXPECT_NE(fb.main_error.find("truncated"), std::string::npos) << fb.main_error;
  expectEntriesEqual(sampleData(1.0), fb.data, 1e-12);
}

TEST(CalibrationFile, FallbackReportsBothProblemsAndFirstStart) {
  TempDir dir;
  const std::string path = dir.path() + "/calibration.yaml";
  const CalibrationLoadResult none = loadCalibrationWithFallback(path);
  EXPECT_EQ(none.source, CalibrationSource::None);
  EXPECT_TRUE(none.data.entries.empty());

  writeAll(path, "garbage");
  try {
    loadCalibrationWithFallback(path);
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("no backup"), std::string::npos) << e.what();
  }
  writeAll(calibrationBackupPath(path), "more garbage");
  try {
    loadCalibrationWithFallback(path);
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("backup refused too"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(calibrationBackupPath(path)), std::string::npos) << e.what();
  }
  // Main missing, good backup: the backup is used and that is reported.
  ::unlink(path.c_str());
  writeAll(calibrationBackupPath(path), serializeCalibration(sampleData()));
  const CalibrationLoadResult fb = loadCalibrationWithFallback(path);
  EXPECT_EQ(fb.source, CalibrationSource::Backup);
  EXPECT_NE(fb.main_error.find("does not exist"), std::string::npos);
}

TEST(CalibrationFile, InvalidEntriesAreRefusedNamingTheEntry) {
  const std::string text = serializeCalibration(sampleData());
  // Non-unit quaternion.
  {
    CalibrationData d;
    d.entries.push_back(entry("a", "b", 1.0));
    d.entries[0] = StaticEdge::measured("a", "b", Mat3::Identity(), d.entries[0].translation(), d.entries[0].covariance());
    const std::string t = serializeCalibration(d);
    expectRefused(edited(t, "rotation: [0, 0, 0, 1]", "rotation: [0, 0, 0, 1.01]"),
                  {"entry #1 'a -> b'", "not unit", "(line"});
  }
  // Not PSD covariance.
  {
    CalibrationData d;
    d.entries.push_back(entry("a", "b", 1.0));
    d.entries[0] = StaticEdge::measured("a", "b", d.entries[0].rotation(), d.entries[0].translation(), Mat6::Identity());
    const std::string t = serializeCalibration(d);
    expectRefused(edited(t, "covariance: [1, 0", "covariance: [-1, 0"),
                  {"entry #1 'a -> b'", "positive semi-definite"});
  }
  // NaN.
  expectRefused(edited(text, "translation: [", "translation: [.nan, "), {"entry #1", "translation"});
  // Missing key, unknown key, duplicate child, wrong format/version.
  expectRefused(edited(text, "    child: \"pointer_tip\"\n", ""), {"entry #1", "missing required key 'child'"});
  expectRefused(edited(text, "    child: \"pointer_tip\"\n", "    child: \"pointer_tip\"\n    valid: true\n"),
                {"entry #1", "unknown key 'valid'"});
  expectRefused(edited(text, "child: \"ct\"", "child: \"pointer_tip\""), {"entry #2", "duplicate child"});
  expectRefused(edited(text, "version: 1", "version: 99"), {"unsupported version 99"});
  expectRefused(edited(text, "format: surgnav_calibration", "format: other"), {"format is 'other'"});
  expectRefused(edited(text, "samples: 412", "samples: -3"), {"entry #1", "samples"});
  // A hand-edited file with checksum none and valid content is accepted.
  EXPECT_NO_THROW(parseCalibration(edited(text, "residual: ", "residual: "), "x"));
  // Malformed checksum, content after it.
  expectRefused(text.substr(0, text.rfind("checksum:")) + "checksum: \"md5:zz\"\n", {"malformed checksum"});
  expectRefused(text + "extra: 1\n", {"content after the checksum line"});
}

TEST(CalibrationFile, RefusesToSaveInvalidData) {
  TempDir dir;
  const std::string path = dir.path() + "/c.yaml";
  CalibrationData d = sampleData();
  d.entries[1].placeholder = true;  // a placeholder stands for a missing calibration: never stored
  EXPECT_THROW(saveCalibrationFile(path, d), ConfigError);
  EXPECT_TRUE(dir.files().empty());
  d = sampleData();
  d.entries.push_back(d.entries[0]);
  EXPECT_THROW(saveCalibrationFile(path, d), ConfigError);
  EXPECT_TRUE(dir.files().empty());
}

TEST(CalibrationFile, UpsertAndRemove) {
  CalibrationData d = sampleData();
  StaticEdge e = entry("pointer", "pointer_tip", 7.0);
  d.upsert(e);
  ASSERT_EQ(d.entries.size(), 2u);
  EXPECT_DOUBLE_EQ(d.find("pointer_tip")->provenance.residual, e.provenance.residual);
  d.upsert(entry("us_probe", "us_image", 2.0));
  EXPECT_EQ(d.entries.size(), 3u);
  EXPECT_TRUE(d.remove("ct"));
  EXPECT_FALSE(d.remove("ct"));
  EXPECT_EQ(d.find("ct"), nullptr);
}

TEST(CalibrationFile, LeftoverTempFileOfACrashedSaveIsHarmless) {
  TempDir dir;
  const std::string path = dir.path() + "/calibration.yaml";
  saveCalibrationFile(path, sampleData(1.0));
  // A save killed after writing half of its temp file leaves it behind; the target is untouched.
  const std::string text = serializeCalibration(sampleData(2.0));
  const std::string leftover = dir.path() + "/.calibration.yaml.tmp.crash1";
  writeAll(leftover, text.substr(0, text.size() / 2));
  const CalibrationLoadResult r = loadCalibrationWithFallback(path);
  EXPECT_EQ(r.source, CalibrationSource::Main);
  expectEntriesEqual(sampleData(1.0), r.data, 1e-12);
  saveCalibrationFile(path, sampleData(3.0));
  expectEntriesEqual(sampleData(3.0), loadCalibrationFile(path), 1e-12);
  expectEntriesEqual(sampleData(1.0), loadCalibrationFile(calibrationBackupPath(path)), 1e-12);
  ::unlink(leftover.c_str());
}

TEST(CalibrationFile, RelationsRoundTripAsVersionTwo) {
  CalibrationData data = sampleData();
  StoredRelation r;
  r.name = "second_reference";
  r.relation = entry("patient_ref", "patient_ref2", 2.0);
  r.relation.provenance.method = "capture_relation";
  data.relations.push_back(r);
  const std::string text = serializeCalibration(data);
  EXPECT_NE(text.find("version: 2"), std::string::npos);
  const CalibrationData back = parseCalibration(text, "x");
  expectEntriesEqual(data, back, 1e-12);
  ASSERT_EQ(back.relations.size(), 1u);
  EXPECT_EQ(back.relations[0].name, "second_reference");
  EXPECT_LE((back.relations[0].relation.translation() - r.relation.translation()).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_LE((back.relations[0].relation.covariance() - r.relation.covariance()).cwiseAbs().maxCoeff(), 0.0);
  // A relations section in a version 1 file is refused; two relations of one name too.
  expectRefused(edited(text, "version: 2", "version: 1"), {"'relations' needs version 2"});
  data.relations.push_back(r);
  EXPECT_THROW(serializeCalibration(data), ConfigError);
}

// Found by fuzz_calibration_file (seed regression-invalid-utf8-date.yaml): yaml-cpp's emitter replaces invalid
// UTF-8 and noncharacters with U+FFFD, so a stored name or note would silently change on the next save. Such an
// entry is refused when saved and when read, naming the field; valid multi-byte text round-trips exactly.
TEST(CalibrationFile, TextTheEmitterWouldRewriteIsRefused) {
  TempDir dir;
  const std::string path = dir.path() + "/c.yaml";
  const char* bad[] = {"\xC3", "\xC0\xAF", "\xED\xA0\x80", "\xEF\xB7\x90", "\xEF\xBF\xBE", "\xF4\x90\x80\x80", "a\xFF"};
  for (const char* text : bad) {
    SCOPED_TRACE(::testing::PrintToString(std::string(text)));
    CalibrationData d = sampleData();
    d.entries[0].provenance.note = text;
    try {
      saveCalibrationFile(path, d);
      ADD_FAILURE() << "saved";
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find("provenance note is not valid UTF-8"), std::string::npos) << e.what();
    }
    EXPECT_TRUE(dir.files().empty());
  }
  CalibrationData d = sampleData();
  d.entries[0].provenance.note = "Dr. M\xC3\xBCller, \xE2\x80\x9C" "CT\xE2\x80\x9D \xF0\x9F\xA9\xBA";
  saveCalibrationFile(path, d);
  EXPECT_EQ(loadCalibrationFile(path).entries[0].provenance.note, d.entries[0].provenance.note);
  // Read side: a file written by hand with a raw invalid byte in a frame name is refused naming the field.
  std::string text = serializeCalibration(d);
  const std::string child = d.entries[0].child;
  text.replace(text.find(child), child.size(), child + "\xFF");
  text = text.substr(0, text.rfind("checksum:")) + "checksum: none\n";  // as a hand edit marks itself
  try {
    parseCalibration(text, "hand-edited");
    ADD_FAILURE() << "parsed";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("child is not valid UTF-8"), std::string::npos) << e.what();
  }
}
