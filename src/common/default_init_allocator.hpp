// An allocator whose resize() leaves new elements default-initialised (no zeroing pass) where no
// value is given: for large arrays whose every element is written before it is read (the ribbon
// vertices, joined from the tessellation's parts on all cores).
//
// Plain pages, not huge ones (common/huge_pages.hpp): on this kind of VM a fresh 2 MiB page costs
// more to fault in than the raster's random reads gain from the TLB (1M furball: tessellation
// 1.52 s with 4 KiB pages, 2.09 s with huge ones; raster 1.26 against 1.29 s).
#pragma once
#include <memory>
#include <new>
#include <type_traits>
#include <utility>

namespace hairusd {

template <class T>
struct DefaultInitAllocator : std::allocator<T> {
    using value_type = T;
    template <class U>
    struct rebind {
        using other = DefaultInitAllocator<U>;
    };
    DefaultInitAllocator() = default;
    template <class U>
    DefaultInitAllocator(const DefaultInitAllocator<U>&) noexcept {}
    template <class U>
    void construct(U* p) noexcept(std::is_nothrow_default_constructible<U>::value) {
        ::new (static_cast<void*>(p)) U;
    }
    template <class U, class... Args>
    void construct(U* p, Args&&... args) {
        ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
    }
};

}  // namespace hairusd
