"""split_waits variant: the split step with every block of a phase on a fixed thread (thread t
runs blocks t, t + threads, ...; the serial phases on thread 0) and a barrier after every phase,
instead of tickets from a shared counter: the agents a thread moves are the ones whose inputs
it computes next step, so their positions stay in its cache. The same work per block, so the
same bits (split_waits compares the results).

    python benchmarks/split_waits.py --variant benchmarks/ab_variants/split_affinity.py \
        --method potential --agents 5000 --steps 3000 --rounds 4
"""
import taichi as ti

from tiring.kernels import split_step as ss


def make(method, rule, threads: int, blocks: int):
    sp = ss.Control(blocks)
    plan = ss.phases(method, rule)
    begin, phase = ss.method_phases(method, rule, sp)
    ctl = sp.ctl
    serials = [serial for _, serial in plan]

    @ti.func
    def barrier(bar):
        ti.atomic_add(ctl[ss.DONE], 1)
        while ti.atomic_add(ctl[ss.DONE], 0) < bar:
            pass

    @ti.kernel
    def run(state: ti.template(), s: ti.i32, n_steps: ti.i32, record_every: ti.i32,
            record_base: ti.i32):
        for j in range(48):
            ctl[j] = 0
        ctl[ss.RECORD_EVERY] = record_every
        ctl[ss.RECORD_BASE] = record_base
        ti.loop_config(block_dim=1)  # one iteration per thread
        for t in range(threads):
            if n_steps > 0:
                if t == 0:
                    begin(state, s, state.step[s])
                bar = threads
                barrier(bar)
                j = 0
                while j < n_steps and ti.atomic_add(ctl[ss.STOP], 0) == 0:
                    k = state.step[s]
                    for q in ti.static(range(len(plan))):
                        if ti.static(serials[q]):
                            if t == 0:
                                phase(state, s, k, 0, q, j + 1 < n_steps)
                        else:
                            b = t
                            while b < ti.static(blocks):
                                phase(state, s, k, b, q, j + 1 < n_steps)
                                b += threads
                        bar += threads
                        barrier(bar)
                    j += 1

    return run
