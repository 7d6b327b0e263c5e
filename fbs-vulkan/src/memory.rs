//! Memory-type selection: pure functions over the device's memory-property table, so that the
//! choices can be unit-tested against the tables of real devices without one.
//!
//! Every buffer the kernel reads or writes (`main` buffers) goes into the best *device* type.
//! On a discrete GPU (some heap is not device-local: system memory) that is device-local and
//! not host-visible (the VRAM), else any device-local type, else any type at all. On unified
//! memory (every heap device-local: integrated GPUs, lavapipe) it is the device-local type that
//! is also host-visible, coherent and cached where there is one, so that nothing is copied.
//! Whether a main buffer needs a *staging* buffer then follows from the type it got:
//!
//! - upload (scene and parameters): direct, through a persistent mapping, when the main type is
//!   host-visible; else staged through a host-visible buffer (coherent preferred) and a copy;
//! - readback (the output pixels): direct when the main type is host-visible and host-cached
//!   (or no cached type exists, so a staging buffer would be no faster); else staged into a
//!   host-visible buffer, cached preferred (reads from uncached, write-combined memory such as
//!   a discrete GPU's BAR window are very slow).
//!
//! Types with flags the backend does not handle (protected, lazily allocated, AMD's
//! device-coherent/uncached) are never chosen. Within a tier the first matching type wins: the
//! Vulkan specification orders the types so that earlier ones are the better choice.

use ash::vk::{self, MemoryPropertyFlags as F};

/// What a host-visible (staging) allocation is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Transfer {
    /// The host writes, the device reads.
    Upload,
    /// The device writes, the host reads.
    Readback,
}

/// Where a main buffer lives and whether it needs a staging buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Plan {
    /// Memory type of the buffer the kernel binds.
    pub(crate) device: u32,
    /// Whether the host reaches it through a staging buffer (else it is mapped directly).
    pub(crate) staged: bool,
}

fn usable(t: &vk::MemoryType) -> bool {
    let bad = F::PROTECTED
        | F::LAZILY_ALLOCATED
        | F::DEVICE_COHERENT_AMD
        | F::DEVICE_UNCACHED_AMD
        | F::RDMA_CAPABLE_NV;
    !t.property_flags.intersects(bad)
}

/// The first allowed type (bit set in `type_bits`) that has every flag of `want` and none of
/// `avoid`, trying the tiers in order.
fn first(types: &[vk::MemoryType], type_bits: u32, tiers: &[(F, F)]) -> Option<u32> {
    for &(want, avoid) in tiers {
        for (i, t) in types.iter().enumerate().take(32) {
            if type_bits & (1 << i) != 0
                && usable(t)
                && t.property_flags.contains(want)
                && !t.property_flags.intersects(avoid)
            {
                return Some(i as u32);
            }
        }
    }
    None
}

/// The device's memory-property table (types and heaps), as
/// `vkGetPhysicalDeviceMemoryProperties` reports it.
#[derive(Clone, Debug, Default)]
pub(crate) struct Table {
    pub(crate) types: Vec<vk::MemoryType>,
    pub(crate) heaps: Vec<vk::MemoryHeap>,
}

impl Table {
    pub(crate) fn new(p: &vk::PhysicalDeviceMemoryProperties) -> Table {
        Table {
            types: p.memory_types_as_slice().to_vec(),
            heaps: p.memory_heaps_as_slice().to_vec(),
        }
    }

    /// Unified memory: every heap is device-local (no separate system-memory heap).
    pub(crate) fn unified(&self) -> bool {
        !self.heaps.is_empty()
            && self
                .heaps
                .iter()
                .all(|h| h.flags.contains(vk::MemoryHeapFlags::DEVICE_LOCAL))
    }

    /// Size of the heap of memory type `t`.
    pub(crate) fn heap_size(&self, t: u32) -> u64 {
        let h = self.types[t as usize].heap_index as usize;
        self.heaps.get(h).map_or(0, |h| h.size)
    }
}

/// The memory type for a buffer the kernel binds.
pub(crate) fn device_type(table: &Table, type_bits: u32) -> Option<u32> {
    let (dl, hv, hc, ca) = (
        F::DEVICE_LOCAL,
        F::HOST_VISIBLE,
        F::HOST_COHERENT,
        F::HOST_CACHED,
    );
    let none = F::empty();
    if table.unified() {
        first(
            &table.types,
            type_bits,
            &[
                (dl | hv | hc | ca, none),
                (dl | hv | hc, none),
                (dl | hv, none),
                (dl, none),
                (none, none),
            ],
        )
    } else {
        first(
            &table.types,
            type_bits,
            &[(dl, hv), (dl, none), (none, none)],
        )
    }
}

/// The memory type for a host-visible buffer (a staging buffer, or the target of a direct
/// mapping).
pub(crate) fn host_type(table: &Table, type_bits: u32, dir: Transfer) -> Option<u32> {
    let types = &table.types;
    let hv = F::HOST_VISIBLE;
    let hc = F::HOST_COHERENT;
    let cached = F::HOST_CACHED;
    match dir {
        // Staging for uploads: plain system memory first, so the small BAR heap stays free.
        Transfer::Upload => first(
            types,
            type_bits,
            &[
                (hv | hc, F::DEVICE_LOCAL),
                (hv | hc, F::empty()),
                (hv, F::empty()),
            ],
        ),
        Transfer::Readback => first(
            types,
            type_bits,
            &[
                (hv | hc | cached, F::empty()),
                (hv | cached, F::empty()),
                (hv | hc, F::empty()),
                (hv, F::empty()),
            ],
        ),
    }
}

/// Where a main buffer with these allowed types goes, and whether the host needs a staging
/// buffer to reach it in direction `dir`. None: no allowed type at all.
pub(crate) fn plan(table: &Table, type_bits: u32, dir: Transfer) -> Option<Plan> {
    let types = &table.types;
    let device = device_type(table, type_bits)?;
    let flags = types[device as usize].property_flags;
    let direct = flags.contains(F::HOST_VISIBLE)
        && match dir {
            Transfer::Upload => true,
            Transfer::Readback => {
                flags.contains(F::HOST_CACHED)
                    || first(
                        types,
                        u32::MAX,
                        &[(F::HOST_VISIBLE | F::HOST_CACHED, F::empty())],
                    )
                    .is_none()
            }
        };
    Some(Plan {
        device,
        staged: !direct,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const DL: F = F::DEVICE_LOCAL;
    const HV: F = F::HOST_VISIBLE;
    const HC: F = F::HOST_COHERENT;
    const CA: F = F::HOST_CACHED;
    const ALL: u32 = u32::MAX;
    const GIB: u64 = 1 << 30;

    /// A table from (flags, heap) pairs and heaps given as (device-local, size).
    fn table(types: &[(F, u32)], heaps: &[(bool, u64)]) -> Table {
        Table {
            types: types
                .iter()
                .map(|&(property_flags, heap_index)| vk::MemoryType {
                    property_flags,
                    heap_index,
                })
                .collect(),
            heaps: heaps
                .iter()
                .map(|&(dl, size)| vk::MemoryHeap {
                    size,
                    flags: if dl {
                        vk::MemoryHeapFlags::DEVICE_LOCAL
                    } else {
                        vk::MemoryHeapFlags::empty()
                    },
                })
                .collect(),
        }
    }

    /// Mesa lavapipe (llvmpipe): one device-local heap, one type with every host flag.
    fn lavapipe() -> Table {
        table(&[(DL | HV | HC | CA, 0)], &[(true, 2 * GIB)])
    }

    /// A discrete NVIDIA GPU with resizable BAR.
    fn nvidia() -> Table {
        table(
            &[
                (F::empty(), 1),
                (DL, 0),
                (HV | HC, 1),
                (HV | HC | CA, 1),
                (DL | HV | HC, 2),
            ],
            &[(true, 8 * GIB), (false, 16 * GIB), (true, 8 * GIB)],
        )
    }

    /// A discrete AMD GPU (RADV): the 256 MiB BAR window and AMD's device-coherent types.
    fn amd() -> Table {
        let amd = F::DEVICE_COHERENT_AMD | F::DEVICE_UNCACHED_AMD;
        table(
            &[
                (DL, 0),
                (DL, 0),
                (HV | HC, 1),
                (DL | HV | HC, 2),
                (HV | HC | CA, 1),
                (DL | amd, 0),
                (HV | HC | amd, 1),
            ],
            &[(true, 8 * GIB), (false, 16 * GIB), (true, 256 << 20)],
        )
    }

    /// An integrated Intel GPU (ANV): unified memory, one device-local heap.
    fn intel() -> Table {
        table(
            &[(DL, 0), (DL | HV | HC, 0), (DL | HV | HC | CA, 0)],
            &[(true, 12 * GIB)],
        )
    }

    /// A mobile-style unified table whose host-visible type is not coherent, and lazy memory.
    fn noncoherent() -> Table {
        table(
            &[(DL, 0), (DL | HV | CA, 0), (DL | F::LAZILY_ALLOCATED, 0)],
            &[(true, 4 * GIB)],
        )
    }

    #[test]
    fn lavapipe_maps_everything_directly() {
        let m = lavapipe();
        assert!(m.unified());
        for dir in [Transfer::Upload, Transfer::Readback] {
            assert_eq!(
                plan(&m, ALL, dir),
                Some(Plan {
                    device: 0,
                    staged: false
                })
            );
            assert_eq!(host_type(&m, ALL, dir), Some(0));
        }
    }

    #[test]
    fn discrete_nvidia_uses_vram_and_staging() {
        let m = nvidia();
        assert!(!m.unified());
        assert_eq!(
            plan(&m, ALL, Transfer::Upload),
            Some(Plan {
                device: 1,
                staged: true
            })
        );
        assert_eq!(
            plan(&m, ALL, Transfer::Readback),
            Some(Plan {
                device: 1,
                staged: true
            })
        );
        assert_eq!(host_type(&m, ALL, Transfer::Upload), Some(2));
        assert_eq!(host_type(&m, ALL, Transfer::Readback), Some(3));
        assert_eq!(m.heap_size(1), 8 * GIB);
    }

    #[test]
    fn discrete_amd_avoids_bar_and_device_coherent_types() {
        let m = amd();
        assert_eq!(
            plan(&m, ALL, Transfer::Upload),
            Some(Plan {
                device: 0,
                staged: true
            })
        );
        assert_eq!(
            plan(&m, ALL, Transfer::Readback),
            Some(Plan {
                device: 0,
                staged: true
            })
        );
        assert_eq!(host_type(&m, ALL, Transfer::Upload), Some(2));
        assert_eq!(host_type(&m, ALL, Transfer::Readback), Some(4));
        // Only the AMD-specific types allowed: nothing usable.
        assert_eq!(device_type(&m, (1 << 5) | (1 << 6)), None);
    }

    #[test]
    fn integrated_intel_maps_directly_and_reads_cached() {
        let m = intel();
        assert!(m.unified());
        assert_eq!(
            plan(&m, ALL, Transfer::Upload),
            Some(Plan {
                device: 2,
                staged: false
            })
        );
        assert_eq!(
            plan(&m, ALL, Transfer::Readback),
            Some(Plan {
                device: 2,
                staged: false
            })
        );
        // Without the cached type: uploads still direct; readback from uncached memory is
        // staged into... nothing better exists among the allowed types, but the table has a
        // cached type, so a staging buffer (which may use it) is asked for.
        assert_eq!(
            plan(&m, 0b011, Transfer::Upload),
            Some(Plan {
                device: 1,
                staged: false
            })
        );
        assert_eq!(
            plan(&m, 0b011, Transfer::Readback),
            Some(Plan {
                device: 1,
                staged: true
            })
        );
        // Only the non-host-visible type allowed: staged both ways.
        assert_eq!(
            plan(&m, 0b001, Transfer::Upload),
            Some(Plan {
                device: 0,
                staged: true
            })
        );
    }

    #[test]
    fn type_bits_restrict_the_choice() {
        let m = nvidia();
        // Only host memory allowed: the main buffer goes there, mapped directly.
        assert_eq!(
            plan(&m, 0b1100, Transfer::Upload),
            Some(Plan {
                device: 2,
                staged: false
            })
        );
        assert_eq!(
            plan(&m, 0b1000, Transfer::Readback),
            Some(Plan {
                device: 3,
                staged: false
            })
        );
        // Only the BAR window: direct uploads, staged (cached) readback.
        assert_eq!(
            plan(&m, 0b10000, Transfer::Upload),
            Some(Plan {
                device: 4,
                staged: false
            })
        );
        assert_eq!(
            plan(&m, 0b10000, Transfer::Readback),
            Some(Plan {
                device: 4,
                staged: true
            })
        );
        assert_eq!(plan(&m, 0, Transfer::Upload), None);
        assert_eq!(host_type(&m, 0b0011, Transfer::Upload), None);
    }

    #[test]
    fn noncoherent_and_lazy_types() {
        let m = noncoherent();
        assert_eq!(host_type(&m, ALL, Transfer::Upload), Some(1));
        assert_eq!(host_type(&m, ALL, Transfer::Readback), Some(1));
        assert_eq!(
            device_type(&m, 0b100),
            None,
            "lazily allocated memory is for images only"
        );
        assert_eq!(
            plan(&m, ALL, Transfer::Readback),
            Some(Plan {
                device: 1,
                staged: false
            })
        );
    }

    #[test]
    fn uncached_direct_readback_when_nothing_is_cached() {
        let m = table(&[(DL | HV | HC, 0)], &[(true, GIB)]);
        assert_eq!(
            plan(&m, ALL, Transfer::Readback),
            Some(Plan {
                device: 0,
                staged: false
            })
        );
    }

    #[test]
    fn empty_table_has_nothing() {
        let m = Table::default();
        assert!(!m.unified());
        assert_eq!(plan(&m, ALL, Transfer::Upload), None);
        assert_eq!(host_type(&m, ALL, Transfer::Readback), None);
    }
}
