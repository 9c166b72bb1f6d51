//! Text-feature helpers: unit normalisation and cosine, the offline hashed embedder, and the
//! cache that every text backend sits behind (class names are embedded once per frame).

use super::{PerceptionError, TextEmbedder};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// Scales `v` to unit length in place. A zero or non-finite vector becomes all zeros (and
/// `false` is returned), so no NaN leaves here.
pub fn l2_normalize(v: &mut [f32]) -> bool {
    let norm = v.iter().map(|&x| x as f64 * x as f64).sum::<f64>().sqrt();
    if norm.is_finite() && norm > 1e-12 {
        v.iter_mut().for_each(|x| *x = (*x as f64 / norm) as f32);
        true
    } else {
        v.iter_mut().for_each(|x| *x = 0.0);
        false
    }
}

/// Cosine similarity; 0 when either vector is zero or the lengths differ.
pub fn cosine(a: &[f32], b: &[f32]) -> f32 {
    if a.len() != b.len() {
        return 0.0;
    }
    let (mut ab, mut aa, mut bb) = (0.0f64, 0.0f64, 0.0f64);
    for (&x, &y) in a.iter().zip(b) {
        ab += x as f64 * y as f64;
        aa += x as f64 * x as f64;
        bb += y as f64 * y as f64;
    }
    let den = (aa * bb).sqrt();
    if den > 0.0 && den.is_finite() {
        (ab / den) as f32
    } else {
        0.0
    }
}

/// Dimension of [`HashedTextEmbedder`] vectors (the MiniLM width, so stored features keep
/// one size whichever backend made them).
pub const HASHED_DIM: usize = 384;
/// Non-zero entries per hashed vector.
const HASHED_NONZERO: usize = 16;

/// Offline text features with no model: each normalised text (trimmed, lower-case, single
/// spaces) maps to a fixed sparse ±1 vector drawn from a generator seeded by its FNV-1a hash.
///
/// It carries NO semantics: identical class names give cosine 1, different ones about 0
/// ("mug" is as far from "cup" as from "banana"). It keeps the `w_text` term of Eq. 6 an exact
/// class-name match when the MiniLM weights are not available (`--offline`).
#[derive(Clone, Debug, Default)]
pub struct HashedTextEmbedder;

impl HashedTextEmbedder {
    pub fn new() -> Self {
        Self
    }

    fn embed_one(text: &str) -> Vec<f32> {
        let normalised = text
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ")
            .to_lowercase();
        let mut rng = ChaCha8Rng::seed_from_u64(fnv1a64(normalised.as_bytes()));
        let mut v = vec![0.0f32; HASHED_DIM];
        let value = 1.0 / (HASHED_NONZERO as f32).sqrt();
        for i in rand::seq::index::sample(&mut rng, HASHED_DIM, HASHED_NONZERO) {
            v[i] = if rng.random_bool(0.5) { value } else { -value };
        }
        v
    }
}

/// FNV-1a, 64 bit: a stable hash (std's `DefaultHasher` may change between releases).
fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

impl TextEmbedder for HashedTextEmbedder {
    fn name(&self) -> &str {
        "hashed-v1"
    }

    fn dim(&self) -> usize {
        HASHED_DIM
    }

    fn embed(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, PerceptionError> {
        Ok(texts.iter().map(|t| Self::embed_one(t)).collect())
    }
}

/// Memoises another text embedder. At most `capacity` texts are kept (no eviction: once full,
/// further new texts are embedded every time), so memory stays bounded on a long run.
pub struct CachedTextEmbedder<E> {
    inner: E,
    capacity: usize,
    cache: Mutex<HashMap<String, Vec<f32>>>,
    hits: AtomicU64,
    misses: AtomicU64,
}

impl<E: TextEmbedder> CachedTextEmbedder<E> {
    pub fn new(inner: E, capacity: usize) -> Self {
        Self {
            inner,
            capacity,
            cache: Mutex::new(HashMap::new()),
            hits: AtomicU64::new(0),
            misses: AtomicU64::new(0),
        }
    }

    /// The wrapped embedder.
    pub fn inner(&self) -> &E {
        &self.inner
    }

    /// (texts answered from the cache, texts sent to the model) so far.
    pub fn stats(&self) -> (u64, u64) {
        (
            self.hits.load(Ordering::Relaxed),
            self.misses.load(Ordering::Relaxed),
        )
    }

    /// Number of cached texts.
    pub fn len(&self) -> usize {
        self.lock().len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Vec<f32>>> {
        // Entries are inserted whole, so a map left by a panicking thread is still valid.
        self.cache.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl<E: TextEmbedder> TextEmbedder for CachedTextEmbedder<E> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn dim(&self) -> usize {
        self.inner.dim()
    }

    fn embed(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, PerceptionError> {
        let mut out: Vec<Option<Vec<f32>>> = vec![None; texts.len()];
        let mut missing: Vec<&str> = Vec::new();
        {
            let cache = self.lock();
            for (slot, &t) in out.iter_mut().zip(texts) {
                match cache.get(t) {
                    Some(v) => *slot = Some(v.clone()),
                    None if !missing.contains(&t) => missing.push(t),
                    None => {}
                }
            }
        }
        let hits = out.iter().filter(|o| o.is_some()).count();
        self.hits.fetch_add(hits as u64, Ordering::Relaxed);
        self.misses
            .fetch_add((texts.len() - hits) as u64, Ordering::Relaxed);
        if !missing.is_empty() {
            let fresh = self.inner.embed(&missing)?;
            if fresh.len() != missing.len() {
                return Err(PerceptionError::Count {
                    stage: self.inner.name().to_string(),
                    expected: missing.len(),
                    found: fresh.len(),
                });
            }
            let fresh: HashMap<&str, Vec<f32>> = missing.iter().copied().zip(fresh).collect();
            for (slot, t) in out.iter_mut().zip(texts) {
                if slot.is_none() {
                    *slot = fresh.get(t).cloned();
                }
            }
            let mut cache = self.lock();
            for &t in &missing {
                if cache.len() >= self.capacity {
                    break;
                }
                if let Some(v) = fresh.get(t) {
                    cache.insert(t.to_string(), v.clone());
                }
            }
        }
        // Every slot is filled: hits from the cache, the rest from `fresh`, which holds every
        // missing text.
        Ok(out.into_iter().map(Option::unwrap_or_default).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CLASSES: [&str; 20] = [
        "mug", "cup", "banana", "apple", "book", "keys", "bottle", "bowl", "pen", "orange",
        "plate", "handle", "cabinet", "drawer", "shelf", "table", "chair", "sofa", "lamp", "box",
    ];

    #[test]
    fn normalize_and_cosine() {
        let mut v = vec![3.0, 4.0];
        assert!(l2_normalize(&mut v));
        assert!((v[0] - 0.6).abs() < 1e-6 && (v[1] - 0.8).abs() < 1e-6);
        let mut z = vec![0.0, 0.0];
        assert!(!l2_normalize(&mut z));
        assert_eq!(z, [0.0, 0.0]);
        let mut n = vec![f32::NAN, 1.0];
        assert!(!l2_normalize(&mut n));
        assert_eq!(n, [0.0, 0.0]);
        assert_eq!(cosine(&[1.0, 0.0], &[0.0, 0.0]), 0.0);
        assert_eq!(cosine(&[1.0], &[1.0, 0.0]), 0.0);
        assert!((cosine(&[1.0, 1.0], &[2.0, 2.0]) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn hashed_identity_and_near_orthogonality() -> Result<(), PerceptionError> {
        let e = HashedTextEmbedder::new();
        let v = e.embed(&CLASSES)?;
        assert!(v.iter().all(|x| x.len() == HASHED_DIM));
        for x in &v {
            assert!((x.iter().map(|a| a * a).sum::<f32>() - 1.0).abs() < 1e-5);
        }
        let again = e.embed(&["mug", "  Mug ", "chili  pepper", "Chili Pepper"])?;
        assert_eq!(again[0], v[0]);
        assert_eq!(again[1], v[0], "trim and case do not matter");
        assert!((cosine(&again[2], &again[3]) - 1.0).abs() < 1e-6);
        let (mut max_abs, mut sum_abs, mut n) = (0.0f32, 0.0f32, 0);
        for i in 0..v.len() {
            for j in i + 1..v.len() {
                let c = cosine(&v[i], &v[j]).abs();
                max_abs = max_abs.max(c);
                sum_abs += c;
                n += 1;
            }
        }
        assert!(max_abs <= 0.25, "max |cos| {max_abs}");
        assert!(
            sum_abs / (n as f32) < 0.05,
            "mean |cos| {}",
            sum_abs / n as f32
        );
        Ok(())
    }

    #[test]
    fn fnv1a_matches_published_vectors() {
        // Test vectors of the FNV reference (Noll): "", "a", "foobar".
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x8594_4171_f739_67e8);
    }

    /// Counts the texts a test model was asked for.
    struct Counting(HashedTextEmbedder, AtomicU64);
    impl TextEmbedder for Counting {
        fn name(&self) -> &str {
            "counting"
        }
        fn dim(&self) -> usize {
            HASHED_DIM
        }
        fn embed(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, PerceptionError> {
            self.1.fetch_add(texts.len() as u64, Ordering::Relaxed);
            self.0.embed(texts)
        }
    }

    #[test]
    fn cache_embeds_each_text_once_and_is_bounded() -> Result<(), PerceptionError> {
        let c = CachedTextEmbedder::new(Counting(HashedTextEmbedder, AtomicU64::new(0)), 3);
        let first = c.embed(&["mug", "cup", "mug", "banana"])?;
        assert_eq!(
            c.inner().1.load(Ordering::Relaxed),
            3,
            "duplicates in one batch"
        );
        assert_eq!(first[0], first[2]);
        let second = c.embed(&["banana", "mug", "cup"])?;
        assert_eq!(c.inner().1.load(Ordering::Relaxed), 3, "all from the cache");
        assert_eq!(second[0], first[3]);
        assert_eq!(c.stats(), (3, 4));
        // Full: new texts are embedded but not kept.
        c.embed(&["apple"])?;
        c.embed(&["apple"])?;
        assert_eq!(c.inner().1.load(Ordering::Relaxed), 5);
        assert_eq!(c.len(), 3);
        assert!(c.embed(&[])?.is_empty());
        Ok(())
    }
}
