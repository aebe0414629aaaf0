"""Scratch probe (session 28): where the CUDA update's 'vgn' stage goes on the host."""
import statistics, time, sys
import torch
from nbv_mj.grasping.detection import VGN
from nbv_mj.policies.config import PolicyConfig
from nbv_mj.policies.loop import robot_only_ik
from nbv_mj.policies.policy import NextBestViewPolicy
from nbv_mj.testing.recorded_episode import RecordedEpisode

torch.set_num_threads(1)
ep = RecordedEpisode.load(sys.argv[1])
pol = NextBestViewPolicy(PolicyConfig(device="cuda"), VGN(None, "cuda"), robot_only_ik())
for _ in range(2):
    ep.activate(pol)
    for frame, q in ep.frames:
        pol.update(frame, q)
m = pol.map
vals, wts = m.tsdf.values_torch(), m.tsdf.weights_torch()
graphed = next(iter(pol.vgn._graphs.values()))
torch.cuda.synchronize()

def med(f, n=300):
    ts = []
    for _ in range(n):
        t = time.perf_counter(); f(); ts.append((time.perf_counter() - t) * 1e6)
    return statistics.median(ts)

def empty_inference():
    with torch.inference_mode():
        pass
def empty_nograd():
    with torch.no_grad():
        pass
print("with inference_mode: pass      us", round(med(empty_inference), 1))
print("with no_grad: pass             us", round(med(empty_nograd), 1))
def launch_only():
    with torch.inference_mode():
        graphed.launch(vals, wts)
    torch.cuda.synchronize()
def launch_then_sync_inside():
    with torch.inference_mode():
        graphed.launch(vals, wts)
        torch.cuda.synchronize()
def sync_only():
    torch.cuda.synchronize()
print("sync alone                     us", round(med(sync_only), 1))
print("launch in inference + sync     us", round(med(launch_only), 1))
print("launch + sync inside inference us", round(med(launch_then_sync_inside), 1))
# host time of the launch alone (no sync), then how long the GPU takes
def launch_host():
    with torch.inference_mode():
        graphed.launch(vals, wts)
ts = []
for _ in range(300):
    t = time.perf_counter(); launch_host(); t1 = time.perf_counter(); torch.cuda.synchronize(); t2 = time.perf_counter()
    ts.append(((t1 - t) * 1e6, (t2 - t1) * 1e6))
print("launch host us", round(statistics.median(a for a, _ in ts), 1), " then wait us", round(statistics.median(b for _, b in ts), 1))
# pieces of the start
from nbv_mj.geometry import check_rigid
from nbv_mj.grasping.network import check_tsdf_layout
print("check_rigid us", round(med(lambda: check_rigid(m.T_base_task, "T")), 1))
print("check_tsdf_layout us", round(med(lambda: check_tsdf_layout(vals, wts)), 1))
def copies():
    with torch.inference_mode():
        graphed.values.copy_(vals); graphed.weights.copy_(wts)
print("two copy_ us (host)", round(med(copies), 1))
def replay():
    graphed.graph.replay()
print("replay us (host)", round(med(replay), 1))
torch.cuda.synchronize()
def read():
    with torch.inference_mode():
        graphed.launch(vals, wts)
    t = time.perf_counter()
    with torch.inference_mode():
        graphed.read()
    return (time.perf_counter() - t) * 1e6
rs = [read() for _ in range(300)]
print("read after launch us", round(statistics.median(rs), 1))
# the stage as the update sees it
det = pol.detection
def start_result():
    p = pol.vgn.start_detection(vals, wts, m.T_base_task, pol.config.voxel_size, det)
    t = time.perf_counter()
    p.result()
    return (time.perf_counter() - t) * 1e6
ss = []
for _ in range(300):
    t = time.perf_counter()
    p = pol.vgn.start_detection(vals, wts, m.T_base_task, pol.config.voxel_size, det)
    t1 = time.perf_counter(); p.result(); t2 = time.perf_counter()
    ss.append(((t1 - t) * 1e6, (t2 - t1) * 1e6))
print("start_detection us", round(statistics.median(a for a, _ in ss), 1), " result us", round(statistics.median(b for _, b in ss), 1))
