#!/usr/bin/env python3
"""The best p99 / lone-p50 ratio a server can reach at 50 % of its saturation.

Issue 6 asks for p99 <= 2.5 x the p50 of a lone request at half load. Under Poisson
arrivals that ratio is set mostly by queueing, not by the code: this simulates ideal
FIFO servers with deterministic service (every frame costs the same CPU time, no
overheads at all) and prints p99 / service time for c parallel servers at 50 %
utilisation. On 2 CPU cores a frame needs about 21 ms of one core (13.6 ms model +
decode, planning, gRPC), so the service is at best c = 2 such servers.

    python3 loadtest/tools/queueing_bound.py
"""
import heapq
import random


def p99_over_service(servers, utilisation=0.5, n=400_000, seed=1):
    rng = random.Random(seed)
    service = 1.0
    rate = utilisation * servers / service
    free = [0.0] * servers
    t, sojourn = 0.0, []
    for _ in range(n):
        t += rng.expovariate(rate)
        start = max(heapq.heappop(free), t)
        heapq.heappush(free, start + service)
        sojourn.append(start + service - t)
    sojourn.sort()
    return sojourn[int(0.99 * n)]


if __name__ == "__main__":
    for c in (1, 2, 3, 4, 8):
        print(f"{c} server(s) at 50 % load: p99 = {p99_over_service(c):.2f} x the lone latency")
