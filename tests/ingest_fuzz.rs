//! Property test: a small real recording with its bytes mutated (flips, truncations, splices,
//! length fields overwritten) never panics ingest, never makes it allocate past its bounds
//! (a capped allocator aborts the test if it does), and every error names a channel or says
//! "file". Fed to FrameReader, read_demo_metadata and grounding's ingest path.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod ingest_support;

use std::alloc::System;

use cap::Cap;
use fmimic_cloud::grounding::{GroundingError, GroundingParams, ground};
use fmimic_cloud::ingest::{ChannelMap, FrameReader, IngestLimits, read_demo_metadata};
use fmimic_cloud::reasoner::OfflineReasoner;
use proptest::prelude::*;

#[global_allocator]
static ALLOCATOR: Cap<System> = Cap::new(System, usize::MAX);

/// Bounds of the FrameReader pass: records up to 2 MiB, images up to 64 × 64.
const LIMITS: IngestLimits = IngestLimits {
    max_record_bytes: 2 << 20,
    max_image_pixels: 4096,
    max_image_side: 64,
};
/// Most memory the FrameReader and metadata passes may hold at once beyond what the test holds.
const READER_BOUND: usize = 64 << 20;
/// The same for grounding, which reads under the default limits (records up to 512 MiB).
const GROUND_BOUND: usize = 1200 << 20;

#[derive(Debug, Clone)]
enum Mutation {
    Flip {
        at: f64,
        mask: u8,
    },
    Truncate {
        at: f64,
    },
    Splice {
        from: f64,
        to: f64,
        len: usize,
    },
    /// A little-endian u32 or u64 written over the bytes at `at` (where MCAP keeps lengths).
    Length {
        at: f64,
        value: u64,
        wide: bool,
    },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (0.0..1.0f64, 1..=255u8).prop_map(|(at, mask)| Mutation::Flip { at, mask }),
        (0.0..1.0f64).prop_map(|at| Mutation::Truncate { at }),
        (0.0..1.0f64, 0.0..1.0f64, 1..4096usize).prop_map(|(from, to, len)| Mutation::Splice {
            from,
            to,
            len
        }),
        (
            0.0..1.0f64,
            prop_oneof![
                Just(0u64),
                Just(u64::MAX),
                0..u64::from(u32::MAX),
                Just(1 << 40)
            ],
            any::<bool>()
        )
            .prop_map(|(at, value, wide)| Mutation::Length { at, value, wide }),
    ]
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    let pos = |f: f64, len: usize| ((f * len as f64) as usize).min(len.saturating_sub(1));
    let n = bytes.len();
    if n == 0 {
        return;
    }
    match *m {
        Mutation::Flip { at, mask } => bytes[pos(at, n)] ^= mask,
        Mutation::Truncate { at } => bytes.truncate(pos(at, n)),
        Mutation::Splice { from, to, len } => {
            let (from, to) = (pos(from, n), pos(to, n));
            let piece: Vec<u8> = bytes[from..(from + len).min(n)].to_vec();
            let end = (to + piece.len()).min(n);
            bytes[to..end].copy_from_slice(&piece[..end - to]);
        }
        Mutation::Length { at, value, wide } => {
            let at = pos(at, n);
            let b = if wide {
                value.to_le_bytes().to_vec()
            } else {
                (value as u32).to_le_bytes().to_vec()
            };
            let end = (at + b.len()).min(n);
            bytes[at..end].copy_from_slice(&b[..end - at]);
        }
    }
}

/// Runs `f` with the allocator capped at what is allocated now plus `bound`.
fn bounded<T>(bound: usize, f: impl FnOnce() -> T) -> T {
    ALLOCATOR.set_limit(ALLOCATOR.allocated() + bound).unwrap();
    let out = f();
    ALLOCATOR.set_limit(usize::MAX).unwrap();
    out
}

fn names_channel_or_file(e: &str) -> bool {
    e.contains("channel") || e.contains("file")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]
    #[test]
    fn mutated_recordings_never_panic_or_overallocate(
        mutations in proptest::collection::vec(mutation(), 1..4)
    ) {
        let mut bytes = std::fs::read(ingest_support::small_recording(&[])).unwrap();
        for m in &mutations {
            apply(&mut bytes, m);
        }
        let path = ingest_support::temp("fuzz.mcap");
        std::fs::write(&path, &bytes).unwrap();

        let frames = bounded(READER_BOUND, || -> Result<usize, String> {
            let reader = FrameReader::open_with_limits(&path, ChannelMap::default(), true, LIMITS)
                .map_err(|e| e.to_string())?;
            let mut n = 0;
            for f in reader {
                f.map_err(|e| e.to_string())?;
                n += 1;
            }
            Ok(n)
        });
        if let Err(e) = &frames {
            prop_assert!(names_channel_or_file(e), "{}", e);
        }
        let metadata = bounded(READER_BOUND, || read_demo_metadata(&path).map_err(|e| e.to_string()));
        if let Err(e) = &metadata {
            prop_assert!(names_channel_or_file(e), "{}", e);
        }
        let grounded = bounded(GROUND_BOUND, || {
            ground(&path, None, &GroundingParams::default(), &OfflineReasoner::default())
        });
        if let Err(GroundingError::Ingest(e)) = &grounded {
            let e = e.to_string();
            prop_assert!(names_channel_or_file(&e), "{}", e);
        }
        std::fs::remove_file(&path).ok();
    }
}
