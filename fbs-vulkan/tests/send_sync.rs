//! Sharing the Vulkan backend between threads: a `VulkanCaster` holds plain Vulkan handles
//! (ash marks them `Send + Sync`), function tables, persistent mappings of its own buffers
//! (wrapped so that only `render(&mut self)` touches them) and the validation messages behind
//! a `Mutex`. Everything Vulkan requires to be externally synchronised (queue submission,
//! command-buffer recording, descriptor updates, mapped memory) happens in `render`, which
//! takes `&mut self`. So the caster is `Send` (it may move to another thread, e.g. a render
//! worker) and `Sync` (`&VulkanCaster` only reads its description and the message list).
//! Compile-time checks only: they need no GPU.

use fbs_vulkan::{VulkanCaster, VulkanError, VulkanOptions};

fn assert_send<T: Send>() {}
fn assert_sync<T: Sync>() {}

#[test]
fn the_vulkan_backend_is_send_and_sync() {
    assert_send::<VulkanCaster>();
    assert_sync::<VulkanCaster>();
    assert_send::<std::sync::Mutex<VulkanCaster>>();
    assert_sync::<std::sync::Mutex<VulkanCaster>>();
    assert_send::<Box<dyn fbs_core::RayCaster + Send>>();
    let _boxed: Option<Box<dyn fbs_core::RayCaster + Send>> =
        None::<VulkanCaster>.map(|c| Box::new(c) as Box<dyn fbs_core::RayCaster + Send>);
    assert_send::<VulkanError>();
    assert_sync::<VulkanError>();
    assert_send::<VulkanOptions>();
}
