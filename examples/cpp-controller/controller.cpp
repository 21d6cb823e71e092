// atitude-cpp-controller: control law C of method.md §5 (eq. 32*) in C++17,
// on the C role toolkit (atitude.h, docs/c-api.md). Written from the
// equations: the free prediction Z_free = Phi Z + Gamma (w - D), the
// sensitivities dZ/du = Lambda K and dw/du = K dt, K = I_nom^-1, and the
// weighted least-squares gain u = (S' W S + Pu^-1)^-1 S' W y. Never the
// dynamics. The operations are those of crates/model (control.rs,
// discrete.rs) in the same order, so a lockstep run gives the Rust
// controller's trajectory bit for bit; build with -ffp-contract=off and no
// fast-math (CMakeLists.txt does). Law C only; the bounded correction after
// an estimate jump (controller.recovery), which never engages in a nominal
// run, is not here: README.md.
#include <array>
#include <cstddef>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "atitude.h"

namespace {

template <std::size_t N, std::size_t M>
using Mat = std::array<std::array<double, M>, N>;

// π as Rust's std::f64::consts::PI (the double nearest π)
constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

// products summed in index order from the first term, as nalgebra's gemm
template <std::size_t N, std::size_t M, std::size_t P>
Mat<N, P> mul(const Mat<N, M> &a, const Mat<M, P> &b) {
    Mat<N, P> out{};
    for (std::size_t i = 0; i < N; i++) {
        for (std::size_t j = 0; j < P; j++) {
            double acc = a[i][0] * b[0][j];
            for (std::size_t k = 1; k < M; k++) acc = a[i][k] * b[k][j] + acc;
            out[i][j] = acc;
        }
    }
    return out;
}

template <std::size_t N, std::size_t M>
Mat<M, N> transpose(const Mat<N, M> &a) {
    Mat<M, N> out{};
    for (std::size_t i = 0; i < N; i++)
        for (std::size_t j = 0; j < M; j++) out[j][i] = a[i][j];
    return out;
}

template <std::size_t N>
Mat<N, 1> column(const std::array<double, N> &v) {
    Mat<N, 1> out{};
    for (std::size_t i = 0; i < N; i++) out[i][0] = v[i];
    return out;
}

// 3x3 inverse by cofactors, in nalgebra's order of operations
bool inverse3(const Mat<3, 3> &m, Mat<3, 3> &out) {
    double m11 = m[0][0], m12 = m[0][1], m13 = m[0][2];
    double m21 = m[1][0], m22 = m[1][1], m23 = m[1][2];
    double m31 = m[2][0], m32 = m[2][1], m33 = m[2][2];
    double minor_m12_m23 = m22 * m33 - m32 * m23;
    double minor_m11_m23 = m21 * m33 - m31 * m23;
    double minor_m11_m22 = m21 * m32 - m31 * m22;
    double det = m11 * minor_m12_m23 - m12 * minor_m11_m23 + m13 * minor_m11_m22;
    if (det == 0.0) return false;
    out[0][0] = minor_m12_m23 / det;
    out[0][1] = (m13 * m32 - m33 * m12) / det;
    out[0][2] = (m12 * m23 - m22 * m13) / det;
    out[1][0] = -minor_m11_m23 / det;
    out[1][1] = (m11 * m33 - m31 * m13) / det;
    out[1][2] = (m13 * m21 - m23 * m11) / det;
    out[2][0] = minor_m11_m22 / det;
    out[2][1] = (m12 * m31 - m32 * m11) / det;
    out[2][2] = (m11 * m22 - m21 * m12) / det;
    return true;
}

double sinc(double y) { return y == 0.0 ? 1.0 : std::sin(y) / y; }

double one_minus_cos_over_x2(double x) {
    double s = sinc(0.5 * x);
    return 0.5 * s * s;
}

double x_minus_sin_over_x3(double x) {
    if (std::fabs(x) < 0.1) {
        double x2 = x * x;
        return 1.0 / 6.0 +
               x2 * (-1.0 / 120.0 +
                     x2 * (1.0 / 5040.0 + x2 * (-1.0 / 362880.0 + x2 / 39916800.0)));
    }
    return (x - std::sin(x)) / (x * x * x);
}

struct LawC {
    Mat<3, 3> phi{}, gamma{}, k_nom{};
    Mat<3, 6> gain{};
    std::array<double, 3> d{}, z_ref{}, omega_ref{};
    double tau_max = 0.0, dt = 0.0, base_dt = 0.0;
    bool averaging = false;
    uint64_t period_ns = 1, next_ns = 0;
    std::array<double, 3> acc{}, last_u{};
    uint32_t n_acc = 0;

    // the discrete matrices over the control period (discrete.rs)
    void discrete(double w0, Mat<3, 3> &lambda) {
        double x = w0 * dt;
        double s = std::sin(x), c = std::cos(x);
        double s_w = dt * sinc(x);
        double omc = one_minus_cos_over_x2(x);
        double omc_w = dt * x * omc;
        double omc_w2 = dt * dt * omc;
        double xms_w2 = dt * dt * x * x_minus_sin_over_x3(x);
        phi = {{{c, 0.0, -s}, {0.0, 1.0, 0.0}, {s, 0.0, c}}};
        gamma = {{{s_w, 0.0, -omc_w}, {0.0, dt, 0.0}, {omc_w, 0.0, s_w}}};
        lambda = {{{omc_w2, 0.0, -xms_w2}, {0.0, 0.5 * dt * dt, 0.0}, {xms_w2, 0.0, omc_w2}}};
    }

    int init(const atitude_ctx *ctx) {
        char law[8] = {0};
        atitude_estimator_params q{};
        std::array<double, 3> inertia{}, ref_deg{};
        double rho = 0.0, sigma_deg_s = 0.0, su = 0.0;
        uint64_t base_ns = 0, ctl = 0;
        if (atitude_param_str(ctx, "controller.law", law, sizeof law) != ATITUDE_OK ||
            std::strcmp(law, "C") != 0) {
            atitude_log(0, "C++ controller: only law C (controller.law = \"C\") is implemented");
            return 1;
        }
        if (atitude_estimator_params_get(ctx, &q) != ATITUDE_OK ||
            atitude_timing(ctx, &base_ns, &ctl, nullptr) != ATITUDE_OK ||
            atitude_param_f64(ctx, "controller.period_s", &dt) != ATITUDE_OK ||
            atitude_param_f64(ctx, "controller.rho", &rho) != ATITUDE_OK ||
            atitude_param_f64(ctx, "controller.rate_sigma_deg_s", &sigma_deg_s) != ATITUDE_OK ||
            atitude_param_f64_array(ctx, "controller.attitude_ref_deg", ref_deg.data(), 3) != ATITUDE_OK ||
            atitude_param_f64_array(ctx, "spacecraft.nominal_inertia_kgm2", inertia.data(), 3) != ATITUDE_OK ||
            atitude_param_f64(ctx, "spacecraft.max_torque_nm", &tau_max) != ATITUDE_OK) {
            return 1;
        }
        double avg = 0.0;  // a boolean reads as 1 or 0
        if (atitude_param_f64(ctx, "controller.gyro_averaging", &avg) != ATITUDE_OK) return 1;
        averaging = avg != 0.0;
        // the prior is optional: unset (ATITUDE_ERR_TYPE, the default) is no
        // prior; any other failure is an error
        int rc = atitude_param_f64(ctx, "controller.torque_prior_sigma_nm", &su);
        if (rc != ATITUDE_OK && rc != ATITUDE_ERR_TYPE) return 1;
        bool prior = rc == ATITUDE_OK;
        double recovery = 0.0;
        if (atitude_param_f64(ctx, "controller.recovery", &recovery) == ATITUDE_OK && recovery != 0.0)
            atitude_log(1, "C++ controller: no bounded correction after an estimate jump (controller.recovery is ignored; README.md)");
        period_ns = base_ns * ctl;
        base_dt = static_cast<double>(base_ns) * 1e-9;
        double w0 = q.w0_rps;
        Mat<3, 3> lambda{}, i_nom{};
        discrete(w0, lambda);
        for (int i = 0; i < 3; i++) i_nom[i][i] = inertia[i];
        if (!inverse3(i_nom, k_nom)) return 1;
        d = {0.0, w0, 0.0};
        for (int i = 0; i < 3; i++) z_ref[i] = ref_deg[i] * kDeg;
        Mat<3, 3> f1 = {{{0.0, 0.0, -w0}, {0.0, 0.0, 0.0}, {w0, 0.0, 0.0}}};
        Mat<3, 1> f1z = mul(f1, column(z_ref));
        for (int i = 0; i < 3; i++) omega_ref[i] = d[i] - f1z[i][0];
        // S = [Lambda K; K dt], W = diag(I/sz2, I/sw2), sz2 = rho sw^2 dt^2
        double sw = sigma_deg_s * kDeg;
        double sz2 = rho * sw * sw * dt * dt;
        Mat<3, 3> lk = mul(lambda, k_nom);
        Mat<6, 3> s{};
        for (int i = 0; i < 3; i++) {
            for (int j = 0; j < 3; j++) {
                s[i][j] = lk[i][j];
                s[3 + i][j] = k_nom[i][j] * dt;
            }
        }
        Mat<6, 6> w{};
        for (int i = 0; i < 3; i++) {
            w[i][i] = 1.0 / sz2;
            w[3 + i][3 + i] = 1.0 / (sw * sw);
        }
        Mat<3, 6> st = transpose(s);
        Mat<3, 3> info = mul(mul(st, w), s);
        if (prior) {
            for (int i = 0; i < 3; i++)
                for (int j = 0; j < 3; j++) info[i][j] = info[i][j] + (i == j ? 1.0 : 0.0) / (su * su);
        }
        Mat<3, 3> info_inv{};
        if (!inverse3(info, info_inv)) return 1;
        gain = mul(mul(info_inv, st), w);
        atitude_log(2, "C++ controller: law C of examples/cpp-controller");
        return 0;
    }

    bool is_instant(uint64_t t_ns) {
        uint64_t p = period_ns;
        if (t_ns > next_ns || t_ns + p <= next_ns) {
            uint64_t n = t_ns / p + (t_ns % p != 0);
            next_ns = n * p;
        }
        return t_ns == next_ns;
    }

    // the law: u = gain [Z_ref - Z_free; w_ref - w]
    std::array<double, 3> torque(const std::array<double, 3> &z_hat,
                                 const std::array<double, 3> &omega) const {
        std::array<double, 3> u_in{};
        for (int i = 0; i < 3; i++) u_in[i] = omega[i] - d[i];
        Mat<3, 1> pz = mul(phi, column(z_hat)), gu = mul(gamma, column(u_in));
        std::array<double, 6> y{};
        for (int i = 0; i < 3; i++) {
            y[i] = z_ref[i] - (pz[i][0] + gu[i][0]);
            y[3 + i] = omega_ref[i] - omega[i];
        }
        Mat<3, 1> u = mul(gain, column(y));
        return {u[0][0], u[1][0], u[2][0]};
    }

    int step(const atitude_estimate *e, atitude_command *c) {
        std::array<double, 3> rate{}, omega{}, unsat{}, z{};
        for (int i = 0; i < 3; i++) {
            rate[i] = e->rate_cal_b_rps[i];
            acc[i] = acc[i] + rate[i];
            z[i] = e->angles_rad[i];
        }
        n_acc += 1;
        if (!is_instant(e->header.t_sim_ns)) return 0;
        if (averaging && n_acc > 1) {
            // the mean since the last instant, plus the ramp of the held torque
            Mat<3, 1> ku = mul(k_nom, column(last_u));
            double h = 0.5 * (static_cast<double>(period_ns) * 1e-9 - base_dt);
            for (int i = 0; i < 3; i++) omega[i] = acc[i] / static_cast<double>(n_acc) + ku[i][0] * h;
        } else {
            omega = rate;
        }
        acc = {0.0, 0.0, 0.0};
        n_acc = 0;
        bool usable = true;
        for (int i = 0; i < 3; i++) usable = usable && std::isfinite(z[i]) && std::isfinite(omega[i]);
        bool ready = (e->status & ATITUDE_STATUS_INITIALISED) != 0 && usable;
        if (ready) unsat = torque(z, omega);
        uint32_t sat = 0;
        for (int i = 0; i < 3; i++) {
            double v = unsat[i];
            double u = std::isfinite(v) ? (v < -tau_max ? -tau_max : (v > tau_max ? tau_max : v)) : 0.0;
            if (u != v) sat |= 1u << i;
            c->torque_b_nm[i] = u;
            c->torque_unsat_b_nm[i] = v;
            last_u[i] = u;
        }
        c->saturated = sat;
        c->status = ready ? 0u : ATITUDE_CMD_SAFE;
        return 1;
    }
};

// no exception may leave a callback: these are noexcept
extern "C" int init(void *user, const atitude_ctx *ctx) noexcept {
    return static_cast<LawC *>(user)->init(ctx);
}

extern "C" int step(void *user, const atitude_estimate *e, atitude_command *c) noexcept {
    return static_cast<LawC *>(user)->step(e, c);
}

}  // namespace

int main(int argc, char **argv) {
    static LawC law;
    return atitude_controller_main(argc, argv, init, step, &law);
}
