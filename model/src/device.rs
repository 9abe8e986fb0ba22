//! Devices and the few conversions between plain arrays and tensors that callers need.

use std::sync::OnceLock;

use burn::tensor::{Device, Int, Tensor, TensorData};

/// The pure-Rust CPU backend (burn `flex`); add `.autodiff()` for training.
pub fn cpu_device() -> Device {
    Device::flex()
}

/// Runs `f` on a worker thread of the process's compute pool (rayon, one thread per core, or
/// `RAYON_NUM_THREADS`), so that burn-flex's parallel matmuls inside `f` split across that pool
/// with the caller as one of its workers. Called from an ordinary thread, each parallel matmul
/// would instead hand its work to the global pool and put the caller to sleep until it is done:
/// on the 2-core development machine a `[2560, 512] × [512, 256]` product then takes ≈ 1.3× as
/// long. Nested calls run `f` in place.
pub fn on_compute_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    static POOL: OnceLock<rayon::ThreadPool> = OnceLock::new();
    POOL.get_or_init(|| {
        rayon::ThreadPoolBuilder::new()
            .thread_name(|i| format!("atoc-compute-{i}"))
            .build()
            .expect("starting the compute thread pool")
    })
    .install(f)
}

/// The first CUDA GPU (feature `cuda`).
#[cfg(feature = "cuda")]
pub fn cuda_device() -> Device {
    Device::cuda(0)
}

/// A `[rows, cols]` float tensor from row-major data.
///
/// # Panics
/// If `data.len() != rows * cols`.
pub fn tensor2(data: &[f32], rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    assert_eq!(
        data.len(),
        rows * cols,
        "tensor2: {} values do not fill [{rows}, {cols}]",
        data.len()
    );
    Tensor::from_data(TensorData::new(data.to_vec(), [rows, cols]), device)
}

/// The values of a float tensor, row-major, as f32.
pub fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .try_into_vec_as::<f32>()
        .expect("a float tensor converts to f32")
}

/// A 1-D index tensor (for `select`).
pub(crate) fn index_tensor(idx: &[usize], device: &Device) -> Tensor<1, Int> {
    let v: Vec<i64> = idx.iter().map(|&i| i as i64).collect();
    Tensor::from_data(TensorData::new(v, [idx.len()]), device)
}
