// Vectors whose new elements are left uninitialised (resize writes nothing), for buffers that are
// written in full right after, by the workers: value-initialising them first wrote every fresh page
// on one core, before the workers wrote it again.
#pragma once
#include <memory>
#include <utility>
#include <vector>

namespace hairusd {

// An allocator that default-initialises: nothing for floats, ints and bytes.
template <class T>
struct UninitAllocator : std::allocator<T> {
    template <class U>
    struct rebind {
        using other = UninitAllocator<U>;
    };
    UninitAllocator() = default;
    template <class U>
    UninitAllocator(const UninitAllocator<U>&) noexcept {}
    template <class U>
    void construct(U* p) noexcept {
        ::new (static_cast<void*>(p)) U;  // default-initialised: nothing for floats and ints
    }
    template <class U, class... Args>
    void construct(U* p, Args&&... args) {
        ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
    }
};
template <class T>
using UninitVector = std::vector<T, UninitAllocator<T>>;

}  // namespace hairusd
