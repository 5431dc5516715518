"""Run an SSP in libcosim (libcosimpy) and print the time series of the variables asked for, as JSON.

usage: libcosim_driver.py SYSTEM.ssp DURATION STEP instance.variable [...]
       libcosim_driver.py --fmu UNIT.fmu DURATION STEP      (one FMU alone: prints {"completed": ...})
Meant for an interpreter without this project (tests/export/test_libcosim.py): only libcosim loads the FMUs.
"""
import json
import sys

from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

NS = 1_000_000_000


def name(v):
    return v.decode() if isinstance(v, bytes) else v


def main(ssp, duration, step, labels):
    log_output_level(CosimLogLevel.ERROR)
    steps = int(round(duration / step))
    execution = CosimExecution.from_ssp_file(ssp, step_size=int(round(step * NS)))
    observer = CosimObserver.create_time_series(buffer_size=steps + 10)
    execution.add_observer(observer)
    wanted = []
    for label in labels:
        instance, variable = label.split(".", 1)
        index = execution.slave_index_from_instance_name(instance)
        refs = {name(v.name): v.reference for v in execution.slave_variables(index)}
        wanted.append((label, index, refs[variable]))
        observer.start_time_series(index, refs[variable], CosimVariableType.REAL)
    completed = bool(execution.simulate_until(int(round(duration * NS))))
    series = {}
    for label, index, ref in wanted:
        times, _steps, values = observer.time_series_real_samples(index, ref, from_step=0,
                                                                        sample_count=steps + 1)
        series[label] = {"t": [t / NS for t in times], "values": list(values)}
    print(json.dumps({"completed": completed, "series": series}))


def run_fmu(fmu, duration, step):
    """The FMU alone in an execution of libcosim's fixed-step algorithm, its inputs at their start values."""
    from libcosimpy.CosimSlave import CosimLocalSlave
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_step_size(step_size=int(round(step * NS)))
    execution.add_local_slave(CosimLocalSlave(fmu_path=fmu, instance_name="unit"))
    print(json.dumps({"completed": bool(execution.simulate_until(int(round(duration * NS))))}))


if __name__ == "__main__":
    if sys.argv[1] == "--fmu":
        run_fmu(sys.argv[2], float(sys.argv[3]), float(sys.argv[4]))
    else:
        main(sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), sys.argv[4:])
