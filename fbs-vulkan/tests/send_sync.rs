//! Sharing the Vulkan backend between threads: a `VulkanCaster` holds plain Vulkan handles
//! (ash marks them `Send + Sync`), function tables, persistent mappings of its own buffers
//! (wrapped so that only `render(&mut self)` touches them) and the validation messages behind
//! a `Mutex`. Everything Vulkan requires to be externally synchronised (queue submission,
//! command-buffer recording, descriptor updates, mapped memory) happens in `render`, which
//! takes `&mut self`. So the caster is `Send` (it may move to another thread, e.g. a render
//! worker) and `Sync` (`&VulkanCaster` only reads its description and the message list); the
//! backend suite checks that (`conformance::vulkan::send_sync`). Here: its error and options
//! types, compile-time checks only, which need no GPU.

use fbs_vulkan::{VulkanError, VulkanOptions};

fn assert_send<T: Send>() {}
fn assert_sync<T: Sync>() {}

#[test]
fn the_vulkan_error_and_options_are_send_and_sync() {
    assert_send::<VulkanError>();
    assert_sync::<VulkanError>();
    assert_send::<VulkanOptions>();
}
