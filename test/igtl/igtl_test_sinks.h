// What the server under test delivers: POINT lists (on_points) and log lines, collected thread-safely.
#pragma once

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "igtl_test_client.h"
#include "surgnav/igtl/igtl_server.h"

namespace igtl_test {

/// The server still serves `client`: a STRING sent now arrives with `text`.
inline ::testing::AssertionResult stillServes(surgnav::IgtlServer& server, Client& client, const std::string& text) {
  server.sendString("Alive", text, surgnav::IgtlStamp{});
  const auto m = client.receive();
  if (!m) return ::testing::AssertionFailure() << "nothing arrived (expected '" << text << "')";
  if (m->text != text) return ::testing::AssertionFailure() << "'" << m->text << "' arrived, expected '" << text << "'";
  return ::testing::AssertionSuccess();
}

struct PointLists {
  std::mutex mutex;
  std::condition_variable arrived;
  std::vector<surgnav::IgtlPointList> lists;

  void operator()(const surgnav::IgtlPointList& l) {
    std::lock_guard<std::mutex> lock(mutex);
    lists.push_back(l);
    arrived.notify_all();
  }
  bool waitCount(std::size_t n, double timeout_s = 3.0) {
    std::unique_lock<std::mutex> lock(mutex);
    return arrived.wait_for(lock, std::chrono::duration<double>(timeout_s), [&] { return lists.size() >= n; });
  }
  std::size_t size() {
    std::lock_guard<std::mutex> lock(mutex);
    return lists.size();
  }
  surgnav::IgtlPointList at(std::size_t i) {
    std::lock_guard<std::mutex> lock(mutex);
    return lists.at(i);
  }
};

struct LogLines {
  std::mutex mutex;
  std::vector<std::string> warnings, infos;  // Warn and Error both count as warnings

  void operator()(surgnav::IgtlServer::LogLevel level, const std::string& text) {
    std::lock_guard<std::mutex> lock(mutex);
    (level == surgnav::IgtlServer::LogLevel::Info ? infos : warnings).push_back(text);
  }
  /// How many warnings contain `part`.
  std::size_t warningsWith(const std::string& part) {
    std::lock_guard<std::mutex> lock(mutex);
    std::size_t n = 0;
    for (const auto& w : warnings) n += w.find(part) != std::string::npos ? 1 : 0;
    return n;
  }
  std::string allWarnings() {
    std::lock_guard<std::mutex> lock(mutex);
    std::string out;
    for (const auto& w : warnings) out += w + "\n";
    return out;
  }
};

}  // namespace igtl_test
