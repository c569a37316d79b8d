//! Zero heap allocations per frame, in a binary of their own: the counting
//! allocator in `counting_alloc` is the process's `#[global_allocator]`, so
//! no other test shares it.

mod counting_alloc;

mod affect;
mod animation;
mod decode;
mod emission;
mod pipeline;
mod prosody;
mod retarget;
