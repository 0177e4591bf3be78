"""truss_assembly.machine.keep_freed_memory: freed numpy temporaries are reused, not
page-faulted in again (measured in a fresh interpreter, glibc only)."""

import json
import subprocess
import sys
import textwrap

import pytest

PROBE = textwrap.dedent("""
    import json, resource, sys
    from truss_assembly.machine import keep_freed_memory
    applied = keep_freed_memory() if sys.argv[1] == "tuned" else False
    from truss_assembly.commands.plan import load_scenario, plan_scenario
    from truss_assembly.core.config import default_config_path
    sc = load_scenario(default_config_path().parent / "scenarios" / "paper_fig2.yaml")
    o = sc.options.replace(dt_s=2.0, max_first_milestones=60, time_budget_s=60.0)
    plan_scenario(sc, seed=1, options=o)           # first: tables, imports, warm heap
    r0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(3):                             # the same requests again
        plan_scenario(sc, seed=1, options=o)
    faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - r0) // 3
    print(json.dumps({"applied": applied, "faults": faults}))
""")



def _probe(mode: str, env_extra=None) -> dict:
    import os
    env = dict(os.environ, **(env_extra or {}))
    out = subprocess.run([sys.executable, "-c", PROBE, mode], capture_output=True, text=True,
                         check=True, env=env, timeout=60)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc mallopt")
def test_freed_temporaries_are_reused_without_page_faults():
    default = _probe("default")
    tuned = _probe("tuned")
    assert tuned["applied"]
    # glibc's default maps (or trims and re-grows) the larger temporaries afresh in
    # every request: hundreds of page faults each time; kept in the heap, nearly none
    assert default["faults"] > 500, default
    assert tuned["faults"] < default["faults"] / 4, (tuned, default)   # (~1/10 typical)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc mallopt")
def test_environment_variable_leaves_the_allocator_alone():
    skipped = _probe("tuned", {"TRUSS_ASSEMBLY_MALLOC": "default"})
    assert not skipped["applied"] and skipped["faults"] > 500, skipped


_EPYC = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 26
model\t\t: 2
model name\t: AMD EPYC
stepping\t: 1

processor\t: 1
cpu family\t: 99
model name\t: AMD EPYC
"""


def test_cpu_name_adds_family_model_stepping_to_a_generic_model_name():
    from truss_assembly.machine import cpu_name
    assert cpu_name(_EPYC) == "AMD EPYC (family 26 model 2 stepping 1)"


def test_cpu_name_keeps_a_full_model_name_as_it_is():
    from truss_assembly.machine import cpu_name
    text = ("processor\t: 0\ncpu family\t: 6\nmodel\t\t: 85\n"
            "model name\t: Intel(R) Xeon(R) Platinum 8259CL CPU @ 2.50GHz\n")
    assert cpu_name(text) == "Intel(R) Xeon(R) Platinum 8259CL CPU @ 2.50GHz"


def test_cpu_name_without_cpuinfo_falls_back_to_platform():
    import platform

    from truss_assembly.machine import cpu_name
    expected = platform.processor() or platform.machine() or "unknown CPU"
    assert cpu_name("") == expected
    assert cpu_name("processor\t: 0\ncpu family\t: 26\n") == expected   # no model name
