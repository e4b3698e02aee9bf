// One SAC or TD3 update of service/learner/sac.py and td3.py with the backward written out in
// ATen: the same kernels in the same order as autograd's, without Python or autograd
// bookkeeping per op. service/learner/native/__init__.py builds it; sac.py and td3.py call it
// with their own parameters, Adam moments and generator draws, so every tensor a checkpoint
// holds is the one updated here.
#include <ATen/Parallel.h>
#include <torch/extension.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <tuple>
#include <vector>

using at::Tensor;
using Tensors = std::vector<Tensor>;
using Result = std::tuple<double, Tensor>;  // (loss, mean |Q_k - y| per sample or undefined)

// MKL's thread-local thread count, mkl_service.h's C entry point (the lower-case names are
// its Fortran one, which takes a pointer). Exported by the libtorch_cpu that bundles MKL; weak,
// so a torch built on another BLAS still loads this extension, with the symbol null.
extern "C" int MKL_Set_Num_Threads_Local(int) __attribute__((weak));

namespace {

// Every product goes through product or affine (bias + product) below, so that an update gives
// the same bits on any thread count. On more than one thread MKL may split a product's inner
// sum across the threads, and then its rounding follows the thread count. It does that to
// products with a narrow result (an observation's, an action's or Q's width: seen 3e-5 on
// [11, 256] x [256, 400] at two threads, on [512, 128] x [128, 21] at three), which therefore
// run on one thread (they are small: the split gains little), and beyond two threads also to
// wide sums over the batch (weight gradients: seen on [128, 512] x [512, 256] at four), which
// beyond two threads run on one as well. Everything else splits rows or columns, which keeps
// each sum's order (tests/service/test_native_update.py: one to four threads, the same bits).
constexpr int64_t kNarrow = 64;

class MklThreadsHeld {
 public:
  // `batch_sum`: the product sums over the batch (a weight gradient)
  MklThreadsHeld(int64_t rows, int64_t cols, bool batch_sum) {
    const bool hold = std::min(rows, cols) < kNarrow || (batch_sum && at::get_num_threads() > 2);
    if (hold && MKL_Set_Num_Threads_Local) before_ = MKL_Set_Num_Threads_Local(1);
  }
  ~MklThreadsHeld() {
    if (before_ >= 0) MKL_Set_Num_Threads_Local(before_);
  }
  MklThreadsHeld(const MklThreadsHeld&) = delete;
  MklThreadsHeld& operator=(const MklThreadsHeld&) = delete;

 private:
  int before_ = -1;
};

Tensor product(const Tensor& a, const Tensor& b, bool batch_sum = false) {
  MklThreadsHeld held(a.size(0), b.size(1), batch_sum);
  return at::mm(a, b);
}

// a batch sum into `out` (a weight gradient buffer)
void batch_sum_out(Tensor& out, const Tensor& a, const Tensor& b) {
  MklThreadsHeld held(a.size(0), b.size(1), true);
  at::mm_out(out, a, b);
}

Tensor affine(const Tensor& bias, const Tensor& a, const Tensor& b) {
  MklThreadsHeld held(a.size(0), b.size(1), false);
  return at::addmm(bias, a, b);
}

// Whether MklThreadsHeld can hold MKL to one thread (false: torch uses another BLAS, and the
// thread count may change an update's rounding)
bool thread_count_invariant() { return MKL_Set_Num_Threads_Local != nullptr; }

// Weight gradient of y = x W^T + b (nn.Linear's [out, in]) from d = dL/dy. With a narrow
// input (an observation) MKL is several times faster on x^T d than on d^T x, so that product is
// taken and transposed.
Tensor linear_weight_grad(const Tensor& d, const Tensor& x) {
  if (x.size(1) * 4 < d.size(1)) return product(x.t(), d, true).t().contiguous();
  return product(d.t(), x, true);
}

void adam_step(const Tensors& params, const Tensors& grads, const Tensors& exp_avg,
               const Tensors& exp_avg_sq, const Tensors& steps, double lr) {
  at::_foreach_add_(steps, 1);
  at::_fused_adam_(params, grads, exp_avg, exp_avg_sq, {}, steps, lr, 0.9, 0.999, 0.0, 1e-8,
                   false, false, std::nullopt, std::nullopt);
}

// f(k) for each critic member k. On more than one torch thread, one member per thread, each
// member's products single-threaded side by side: for these layer sizes that is faster than
// splitting every product across the threads (a member's activations stay in its core's cache,
// and there is one fork and join instead of one per op): 2-thread updates 5-9% faster for TD3's
// 400x300 critics, 11-22% for SAC's 256x256 ones.
template <typename F>
void for_members(int64_t n, const F& f) {
  if (n > 1 && at::get_num_threads() > 1 && !at::in_parallel_region()) {
    at::parallel_for(0, n, 1, [&](int64_t begin, int64_t end) {
      at::NoGradGuard no_grad;  // grad mode is thread-local
      for (int64_t k = begin; k < end; ++k) f(k);
    });
  } else {
    for (int64_t k = 0; k < n; ++k) f(k);
  }
}

Tensors concat(const Tensors& a, const Tensors& b) {
  Tensors out(a);
  out.insert(out.end(), b.begin(), b.end());
  return out;
}

// service/learner/ac_networks.py's CriticEnsemble: per layer weights [n, in, out] and biases
// [n, 1, out], ReLU between layers.
struct Critics {
  Tensors w, b;

  // min_k Q_k [batch, 1] of the first two members
  Tensor min2(const Tensor& x) const {
    Tensors q(2);
    for_members(2, [&](int64_t k) { q[k] = forward(k, x, nullptr); });
    return at::minimum(q[0], q[1]);
  }

  // Q_k [batch, 1]; `hidden` gets each hidden layer's activation
  Tensor forward(int64_t k, const Tensor& x, Tensors* hidden) const {
    Tensor z = x;
    const size_t last = w.size() - 1;
    for (size_t i = 0; i < w.size(); ++i) {
      z = affine(b[i][k], z, w[i][k]);
      if (i < last) {
        z = at::relu(z);
        if (hidden) hidden->push_back(z);
      }
    }
    return z;
  }

  // From g = dL/dQ_k: member k's weight gradients into gw/gb (when given), and dL/d(input
  // columns [from, from + n)) (n > 0)
  Tensor backward(int64_t k, const Tensor& g, const Tensors& hidden, const Tensor& x,
                  Tensors* gw, Tensors* gb, int64_t from, int64_t n) const {
    Tensor d = g;
    for (int64_t i = static_cast<int64_t>(w.size()) - 1; i >= 0; --i) {
      const Tensor& inp = i == 0 ? x : hidden[i - 1];
      if (gw) {
        Tensor weight_grad = (*gw)[i][k], bias_grad = (*gb)[i][k];
        batch_sum_out(weight_grad, inp.t(), d);
        at::sum_out(bias_grad, d, {0}, true);
      }
      if (i == 0) break;
      d = at::threshold_backward(product(d, w[i][k].t()), hidden[i - 1], 0);
    }
    return n > 0 ? product(d, w[0][k].narrow(0, from, n).t()) : Tensor();
  }
};

// critic_loss (actor_critic.py): 0.5 * sum_k mean(weights * (Q_k - y)^2), each member's weight
// gradients into gw/gb; with weights also mean_k |Q_k - y| per sample.
Result critic_step(const Critics& c, const Tensor& x, const Tensor& y,
                   const std::optional<Tensor>& weights, Tensors& gw, Tensors& gb) {
  const double batch = static_cast<double>(x.size(0));
  const int64_t members = c.w[0].size(0);
  Tensors errors(members), means(members);
  for_members(members, [&](int64_t k) {
    Tensors hidden;
    Tensor err = c.forward(k, x, &hidden).squeeze(1) - y;
    Tensor sq = err.pow(2);
    Tensor g = err;
    if (weights) {
      sq = sq * *weights;
      g = err * *weights;
    }
    means[k] = sq.mean();
    errors[k] = err;
    c.backward(k, (g / batch).unsqueeze(1), hidden, x, &gw, &gb, 0, 0);
  });
  const double loss = (0.5 * at::stack(means).sum()).item<double>();
  Tensor td_abs = weights ? at::stack(errors).abs().mean(0) : Tensor();
  return {loss, td_abs};
}

// nn.Linear layers (w, b pairs, in order) with ReLU between: `hidden` gets each activation
Tensor mlp_forward(const Tensors& p, size_t layers, const Tensor& s, Tensors* hidden) {
  Tensor z = s;
  for (size_t i = 0; i < layers; ++i) {
    z = affine(p[2 * i + 1], z, p[2 * i].t());
    if (i + 1 < layers) {
      z = at::relu(z);
      if (hidden) hidden->push_back(z);
    }
  }
  return z;
}

// From d = dL/d(last layer's output): every layer's weight and bias gradient
Tensors mlp_backward(const Tensors& p, size_t layers, Tensor d, const Tensor& s,
                     const Tensors& hidden) {
  Tensors grads(p.size());
  for (int64_t i = static_cast<int64_t>(layers) - 1; i >= 0; --i) {
    const Tensor& inp = i == 0 ? s : hidden[i - 1];
    grads[2 * i] = linear_weight_grad(d, inp);
    grads[2 * i + 1] = d.sum(0);
    if (i > 0) d = at::threshold_backward(product(d, p[2 * i]), hidden[i - 1], 0);
  }
  return grads;
}

}  // namespace

// td3.py's update. actor / actor_target: nn.Linear (w, b) pairs ending in tanh; the critics'
// parameters, gradient buffers and Adam state in the critic optimizer's order.
Result td3_update(const Tensor& obs, const Tensor& action, const Tensor& next_obs,
                  const Tensor& reward, const Tensor& not_done, const Tensor& noise,
                  const std::optional<Tensor>& weights, const Tensors& actor,
                  const Tensors& actor_target, const Tensors& cw, const Tensors& cb,
                  const Tensors& cwt, const Tensors& cbt, Tensors gw, Tensors gb,
                  const Tensors& critic_params, const Tensors& critic_grads,
                  const Tensors& critic_m, const Tensors& critic_v, const Tensors& critic_s,
                  const Tensors& actor_m, const Tensors& actor_v, const Tensors& actor_s,
                  bool actor_step, double gamma, double tau, double lr) {
  at::NoGradGuard no_grad;
  const int64_t batch = obs.size(0), od = obs.size(1), ad = action.size(1);
  const size_t layers = actor.size() / 2;
  const Critics online{cw, cb}, target{cwt, cbt};
  Tensor y;
  {
    Tensor next_action =
        (at::tanh(mlp_forward(actor_target, layers, next_obs, nullptr)) + noise).clamp(-1, 1);
    Tensor xn = at::cat({next_obs, next_action}, 1);
    Tensor q = target.min2(xn);
    y = reward + gamma * not_done * q.squeeze(1);
  }
  Result result = critic_step(online, at::cat({obs, action}, 1), y, weights, gw, gb);
  adam_step(critic_params, critic_grads, critic_m, critic_v, critic_s, lr);
  if (!actor_step) return result;
  // -mean Q_1(s, mu(s)), differentiated with respect to the actor only
  Tensors hidden, critic_hidden;
  Tensor a = at::tanh(mlp_forward(actor, layers, obs, &hidden));
  Tensor xa = at::cat({obs, a}, 1);
  online.forward(0, xa, &critic_hidden);
  Tensor g = at::full({batch, 1}, -1.0 / static_cast<double>(batch), obs.options());
  Tensor da = online.backward(0, g, critic_hidden, xa, nullptr, nullptr, od, ad);
  Tensor d = da * (1 - a * a);
  adam_step(actor, mlp_backward(actor, layers, d, obs, hidden), actor_m, actor_v, actor_s, lr);
  at::_foreach_lerp_(concat(cwt, cbt), concat(cw, cb), tau);
  at::_foreach_lerp_(actor_target, actor, tau);
  return result;
}

// sac.py's update. actor: the torso's nn.Linear (w, b) pairs, then the head's ([mean | log
// std]); noise and next_noise: the two N(0, 1) draws of actor.sample, in sac.py's order.
Result sac_update(const Tensor& obs, const Tensor& action, const Tensor& next_obs,
                  const Tensor& reward, const Tensor& not_done, const Tensor& noise,
                  const Tensor& next_noise, const std::optional<Tensor>& weights,
                  const Tensors& actor, const Tensor& log_alpha, bool auto_entropy,
                  double target_entropy, const Tensors& cw, const Tensors& cb,
                  const Tensors& cwt, const Tensors& cbt, Tensors gw, Tensors gb,
                  const Tensors& critic_params, const Tensors& critic_grads,
                  const Tensors& critic_m, const Tensors& critic_v, const Tensors& critic_s,
                  const Tensors& actor_m, const Tensors& actor_v, const Tensors& actor_s,
                  const Tensors& alpha_m, const Tensors& alpha_v, const Tensors& alpha_s,
                  double gamma, double tau, double lr) {
  at::NoGradGuard no_grad;
  const int64_t batch = obs.size(0), od = obs.size(1), ad = action.size(1);
  const size_t layers = actor.size() / 2;
  const double nb = static_cast<double>(batch), half_log_2pi = 0.5 * std::log(2 * M_PI);
  struct Sample {
    Tensor action, log_prob, log_std_raw, std;
    Tensors hidden;
  };
  // GaussianActor.sample: tanh(mean + std * eps) and its log density
  auto sample = [&](const Tensor& s, const Tensor& eps, bool keep) {
    Sample out;
    Tensor head = mlp_forward(actor, layers, s, keep ? &out.hidden : nullptr);
    Tensor mean = head.narrow(1, 0, ad);
    out.log_std_raw = head.narrow(1, ad, ad);
    Tensor log_std = out.log_std_raw.clamp(-20.0, 2.0);
    out.std = log_std.exp();
    out.action = at::tanh(mean + out.std * eps);
    out.log_prob = (-0.5 * eps.pow(2) - log_std - half_log_2pi).sum(-1) -
                   at::log(1.0 - out.action.pow(2) + 1e-6).sum(-1);
    return out;
  };
  Sample pi = sample(obs, noise, true);
  const double alpha = log_alpha.exp().item<double>();  // read before its own step
  if (auto_entropy) {
    Tensor g = -(pi.log_prob + target_entropy).mean().reshape({1});
    adam_step({log_alpha}, {g}, alpha_m, alpha_v, alpha_s, lr);
  }
  const Critics online{cw, cb}, target{cwt, cbt};
  Tensor y;
  {
    Sample next = sample(next_obs, next_noise, false);
    Tensor xn = at::cat({next_obs, next.action}, 1);
    Tensor q = target.min2(xn);
    y = reward + gamma * not_done * (q.squeeze(1) - alpha * next.log_prob);
  }
  Result result = critic_step(online, at::cat({obs, action}, 1), y, weights, gw, gb);
  adam_step(critic_params, critic_grads, critic_m, critic_v, critic_s, lr);
  // mean(alpha log pi - min_k Q_k(s, pi)) through the updated critics, with respect to the
  // actor only; min's gradient goes to the member it picked (the first on a tie)
  Tensor xa = at::cat({obs, pi.action}, 1);
  Tensors h[2], q(2), das(2);
  for_members(2, [&](int64_t k) { q[k] = online.forward(k, xa, &h[k]); });
  Tensor second = (q[1] < q[0]).to(obs.scalar_type());
  const Tensor coef[2] = {(second - 1.0) / nb, -second / nb};
  for_members(2, [&](int64_t k) {
    das[k] = online.backward(k, coef[k], h[k], xa, nullptr, nullptr, od, ad);
  });
  Tensor da = das[0] + das[1];
  Tensor a2 = pi.action.pow(2);
  da = da + (alpha / nb) * 2.0 * pi.action / (1.0 - a2 + 1e-6);
  Tensor du = da * (1.0 - a2);
  Tensor in_range = (pi.log_std_raw >= -20.0).logical_and(pi.log_std_raw <= 2.0);
  Tensor dls = (du * (pi.std * noise) - alpha / nb) * in_range.to(obs.scalar_type());
  Tensors grads = mlp_backward(actor, layers, at::cat({du, dls}, 1), obs, pi.hidden);
  adam_step(actor, grads, actor_m, actor_v, actor_s, lr);
  at::_foreach_lerp_(concat(cwt, cbt), concat(cw, cb), tau);
  return result;
}

// Whether for_members runs the critics one per thread (built with OpenMP, torch's own runtime)
bool parallel_members() {
#ifdef _OPENMP
  return true;
#else
  return false;
#endif
}

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("parallel_members", &parallel_members);
  m.def("thread_count_invariant", &thread_count_invariant);
  m.def("td3_update", &td3_update);
  m.def("sac_update", &sac_update);
}
