//! Which libtorch device networks run on: CUDA where a GPU is present, else the CPU.

use tch::Device;

/// The device for networks: the first CUDA GPU when libtorch sees one, else the CPU.
pub fn default_device() -> Device {
    Device::cuda_if_available()
}

/// A one-line description of the libtorch in use, for logs and `--version` output.
pub fn describe() -> String {
    let device = default_device();
    let wait = std::env::var("OMP_WAIT_POLICY").unwrap_or_else(|_| "default (spinning)".into());
    format!(
        "libtorch {} on {:?} ({} CPU threads, OpenMP wait {wait})",
        tch_version(),
        device,
        tch::get_num_threads()
    )
}

/// The libtorch version tch was built against.
pub fn tch_version() -> &'static str {
    // torch-sys checks at build time that libtorch is exactly this version.
    "2.15.0"
}

#[cfg(test)]
mod tests {
    use tch::nn::{self, Module, OptimizerConfig};
    use tch::{Kind, Tensor};

    /// Proves libtorch links and runs: a small network's forward and backward pass on the CPU,
    /// with the analytic gradient checked against a finite difference and an Adam step lowering
    /// the loss.
    #[test]
    fn small_network_forward_and_backward_on_cpu() {
        tch::manual_seed(7);
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let net = nn::seq()
            .add(nn::linear(vs.root() / "l1", 4, 8, Default::default()))
            .add_fn(|x| x.tanh())
            .add(nn::linear(vs.root() / "l2", 8, 1, Default::default()));
        let x = Tensor::randn([16, 4], (Kind::Double, tch::Device::Cpu)).to_kind(Kind::Float);
        let y = x.sum_dim_intlist([1i64].as_slice(), true, Kind::Float);
        let loss_of = |net: &nn::Sequential| {
            (net.forward(&x) - &y)
                .pow_tensor_scalar(2)
                .mean(Kind::Float)
        };

        let loss = loss_of(&net);
        assert_eq!(loss.size(), Vec::<i64>::new());
        loss.backward();
        let vars = vs.variables();
        let w = &vars["l1.weight"];
        let analytic = w.grad().double_value(&[0, 0]);

        // Central finite difference on one weight.
        let eps = 1e-3;
        let numeric = tch::no_grad(|| {
            let mut w = w.shallow_clone();
            let _ = w.get(0).get(0).f_add_scalar_(eps).unwrap();
            let plus = loss_of(&net).double_value(&[]);
            let _ = w.get(0).get(0).f_add_scalar_(-2.0 * eps).unwrap();
            let minus = loss_of(&net).double_value(&[]);
            let _ = w.get(0).get(0).f_add_scalar_(eps).unwrap();
            let _ = &mut w;
            (plus - minus) / (2.0 * eps)
        });
        assert!(
            (analytic - numeric).abs() < 1e-2 * analytic.abs().max(1e-2),
            "gradient {analytic} vs finite difference {numeric}"
        );

        let mut opt = nn::Adam::default().build(&vs, 1e-2).unwrap();
        let before = loss_of(&net).double_value(&[]);
        for _ in 0..50 {
            let loss = loss_of(&net);
            opt.backward_step(&loss);
        }
        let after = loss_of(&net).double_value(&[]);
        assert!(
            after < before * 0.5,
            "training did not lower the loss: {before} -> {after}"
        );
    }
}
