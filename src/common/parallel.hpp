// Work splitting for the core: every per-hair, per-point or per-fragment loop
// runs through parallel_for so that it uses all cores. Callers release the GIL
// in the bindings before calling in.
#pragma once
#include <algorithm>
#include <cstddef>
#include <thread>
#include <vector>

namespace hairusd {

inline unsigned worker_count() {
    unsigned n = std::thread::hardware_concurrency();
    return n == 0 ? 1u : n;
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

}  // namespace hairusd
