"""
Temporary stand-in for ``core.generate.open_stream`` until the streaming generator lands:
slices ``generate()``'s arrays into the windows the stream API defines (same names and
window boundaries), so the writer side can be built and tested against it.  Not bounded in
memory (the whole run is computed first).
"""

from dataclasses import dataclass
from typing import Iterator

from trajgen_ros.core.generate import generate
from trajgen_ros.core.samples import ImuSamples, NavStates
from trajgen_ros.core.validation import InputError

BLOCK_SAMPLES = 1 << 16


@dataclass(frozen=True)
class Window:
    index: int
    imu: ImuSamples
    ideal_imu: ImuSamples
    truth: NavStates
    t_end: float


def _nav(s, sl):
    return NavStates(t=s.t[sl], q_nb=s.q_nb[sl], v_n=s.v_n[sl], lat=s.lat[sl], lon=s.lon[sl],
                     h=s.h[sl], omega_nb_b=None if s.omega_nb_b is None else s.omega_nb_b[sl],
                     a_n=None if s.a_n is None else s.a_n[sl])


def _imu(s, sl):
    return ImuSamples(t=s.t[sl], dt=s.dt, dtheta=s.dtheta[sl], dv=s.dv[sl],
                      gyro_var=s.gyro_var, accel_var=s.accel_var)


class GenerationStream:
    def __init__(self, gen):
        self._gen = gen
        self.scenario = gen.scenario
        self.trajectory = gen.trajectory
        self.origin = gen.origin
        self.inversion = gen.inversion
        self.seed = gen.seed
        self.error_model = gen.error_model
        self.dt = gen.imu.dt
        self.n_imu = len(gen.imu)
        self.n_truth = len(gen.truth)
        self.duration = gen.trajectory.duration
        self.gyro_var = gen.imu.gyro_var
        self.accel_var = gen.imu.accel_var

    def windows(self, window_s=None, *, start_index=0) -> Iterator[Window]:
        gen = self._gen
        if window_s is None:
            per = BLOCK_SAMPLES
        else:
            if not window_s > 0:
                raise InputError("window_s", "must be > 0", window_s)
            per = max(1, int(round(window_s / self.dt)))
        r = int(round(self.scenario.imu_rate_hz / self.scenario.truth_rate_hz))
        index = 0
        for ka in range(0, self.n_imu, per):
            kb = min(ka + per, self.n_imu)
            ja = 0 if ka == 0 else ka // r + 1
            jb = kb // r + 1
            if index >= start_index:
                yield Window(index=index, imu=_imu(gen.imu, slice(ka, kb)),
                             ideal_imu=_imu(gen.ideal_imu, slice(ka, kb)),
                             truth=_nav(gen.truth, slice(ja, jb)), t_end=kb * self.dt)
            index += 1


def open_stream(scenario, **kwargs):
    return GenerationStream(generate(scenario, **kwargs))
