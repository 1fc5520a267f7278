// Work splitting for the core: every per-hair, per-point or per-fragment loop
// runs through parallel_for so that it uses all cores. Callers release the GIL
// in the bindings before calling in.
#pragma once
#include <algorithm>
#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <thread>
#include <vector>

namespace hairusd {

// The core's threads: HAIRUSD_THREADS when set to a positive number (a farm worker that runs several
// frames at once gives each a share of the cores), else one per hardware thread. Read once.
inline unsigned worker_count() {
    static const unsigned count = [] {
        if (const char* env = std::getenv("HAIRUSD_THREADS")) {
            const long n = std::strtol(env, nullptr, 10);
            if (n > 0) return unsigned(std::min<long>(n, 1024));
        }
        const unsigned n = std::thread::hardware_concurrency();
        return n == 0 ? 1u : n;
    }();
    return count;
}

// Calls fn(begin, end, worker) over [0, n) split into contiguous chunks, one per
// worker. Small ranges run inline: a thread start costs ~20 us.
template <class Fn>
void parallel_for(size_t n, Fn&& fn, size_t min_per_worker = 4096) {
    unsigned workers = worker_count();
    if (n == 0) return;
    size_t usable = std::max<size_t>(1, std::min<size_t>(workers, n / std::max<size_t>(1, min_per_worker)));
    if (usable <= 1) {
        fn(size_t(0), n, 0u);
        return;
    }
    std::vector<std::thread> pool;
    pool.reserve(usable - 1);
    size_t chunk = (n + usable - 1) / usable;
    for (unsigned w = 1; w < usable; ++w) {
        size_t b = w * chunk, e = std::min(n, b + chunk);
        if (b >= e) break;
        pool.emplace_back([&fn, b, e, w] { fn(b, e, w); });
    }
    fn(size_t(0), std::min(n, chunk), 0u);
    for (auto& t : pool) t.join();
}

// Calls fn(begin, end, worker) over [0, n) in chunks of `chunk` items that the
// workers take as they go, so that a worker which loses its core (a shared
// machine) leaves its share to the others instead of holding everyone up. fn may
// run several times on one worker, so it must not assume one call per worker.
template <class Fn>
void parallel_for_dynamic(size_t n, size_t chunk, Fn&& fn) {
    if (n == 0) return;
    chunk = std::max<size_t>(1, chunk);
    const size_t chunks = (n + chunk - 1) / chunk;
    std::atomic<size_t> next{0};
    parallel_for(std::min<size_t>(worker_count(), chunks), [&](size_t, size_t, unsigned w) {
        for (size_t b; (b = next.fetch_add(chunk)) < n;) fn(b, std::min(n, b + chunk), w);
    }, 1);
}

}  // namespace hairusd
