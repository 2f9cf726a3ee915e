// available_cpus(): the CPUs this process may use (see parallel.hpp).
#include <sched.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "celhair/cpp/parallel.hpp"

namespace celhair {
namespace {

int affinity_cpus() {
  const int max_cpus = 8192;
  cpu_set_t* set = CPU_ALLOC(max_cpus);
  if (set == nullptr) return 0;
  const size_t size = CPU_ALLOC_SIZE(max_cpus);
  CPU_ZERO_S(size, set);
  const int count = sched_getaffinity(0, size, set) == 0 ? CPU_COUNT_S(size, set) : 0;
  CPU_FREE(set);
  return count;
}

bool read_file(const std::string& path, std::string& text) {
  std::ifstream in(path);
  if (!in) return false;
  std::ostringstream all;
  all << in.rdbuf();
  text = all.str();
  return true;
}

// CPUs a quota allows: ceil(quota / period); 0 where there is no limit.
int quota_cpus(double quota, double period) {
  if (!(quota > 0.0) || !(period > 0.0)) return 0;
  return std::max(1, static_cast<int>(std::ceil(quota / period)));
}

// cgroup v2 `cpu.max`: "max 100000" (no limit) or "200000 100000".
int cpu_max_cpus(const std::string& path) {
  std::string text;
  if (!read_file(path, text)) return 0;
  std::istringstream words(text);
  std::string quota;
  double period = 0.0;
  if (!(words >> quota >> period) || quota == "max") return 0;
  return quota_cpus(std::atof(quota.c_str()), period);
}

// cgroup v1: cpu.cfs_quota_us (-1: no limit) and cpu.cfs_period_us in one folder.
int cfs_cpus(const std::string& folder) {
  std::string quota, period;
  if (!read_file(folder + "/cpu.cfs_quota_us", quota) || !read_file(folder + "/cpu.cfs_period_us", period))
    return 0;
  return quota_cpus(std::atof(quota.c_str()), std::atof(period.c_str()));
}

// The process's cgroup path per hierarchy, from /proc/self/cgroup ("0::/a/b" for v2,
// "4:cpu,cpuacct:/a/b" for v1); `v1` gets the path of the hierarchy with the cpu
// controller.
void own_cgroups(std::string& v2, std::string& v1) {
  std::ifstream in("/proc/self/cgroup");
  std::string line;
  while (std::getline(in, line)) {
    const size_t a = line.find(':'), b = a == std::string::npos ? a : line.find(':', a + 1);
    if (b == std::string::npos) continue;
    const std::string controllers = line.substr(a + 1, b - a - 1), path = line.substr(b + 1);
    if (controllers.empty()) v2 = path;
    std::istringstream names(controllers);
    std::string name;
    while (std::getline(names, name, ','))
      if (name == "cpu") v1 = path;
  }
}

// The folder and its ancestors up to (and including) root, leaf first.
std::vector<std::string> with_ancestors(const std::string& root, std::string path) {
  std::vector<std::string> out;
  while (!path.empty() && path != "/") {
    out.push_back(root + path);
    const size_t slash = path.find_last_of('/');
    path = slash == std::string::npos ? std::string() : path.substr(0, slash);
  }
  out.push_back(root);
  return out;
}

// The tightest cgroup quota over the process's cgroup and its ancestors; 0: none.
int cgroup_cpus() {
  const char* env = std::getenv("CELHAIR_CGROUP_ROOT");
  const std::string root = env && *env ? env : "/sys/fs/cgroup";
  std::string v2, v1;
  own_cgroups(v2, v1);
  int best = 0;
  auto take = [&](int cpus) {
    if (cpus > 0 && (best == 0 || cpus < best)) best = cpus;
  };
  for (const std::string& folder : with_ancestors(root, v2)) take(cpu_max_cpus(folder + "/cpu.max"));
  for (const char* mount : {"/cpu", "/cpu,cpuacct"})
    for (const std::string& folder : with_ancestors(root + mount, v1)) take(cfs_cpus(folder));
  return best;
}

int count_available_cpus() {
  int cpus = affinity_cpus();
  const int quota = cgroup_cpus();
  if (quota > 0 && (cpus <= 0 || quota < cpus)) cpus = quota;
  return std::max(1, cpus);
}

}  // namespace

int available_cpus() {
  static const int cpus = count_available_cpus();
  return cpus;
}

}  // namespace celhair
