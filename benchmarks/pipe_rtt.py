"""Pipe round trips to a forked process: an int, an action array, one step's arrays; and their pickling."""
import multiprocessing as mp, time, numpy as np, pickle
def w(c):
    while True:
        m = c.recv()
        if m is None: break
        c.send(m)
if __name__ == "__main__":
    ctx = mp.get_context("fork")
    a, b = ctx.Pipe(); p = ctx.Process(target=w, args=(b,)); p.start()
    for payload in [1, np.zeros(4, int), (np.zeros((4,7,7,3),np.uint8), np.zeros(4), np.zeros(4,bool), np.zeros(4,bool), {"agent_pos": np.zeros((4,2),int), "_agent_pos": np.ones(4,bool)})]:
        t0 = time.perf_counter()
        for _ in range(2000):
            a.send(payload); a.recv()
        print(type(payload), (time.perf_counter()-t0)/2000*1e6, "us round trip")
        t0 = time.perf_counter()
        for _ in range(2000): pickle.loads(pickle.dumps(payload))
        print("  pickle+unpickle", (time.perf_counter()-t0)/2000*1e6)
    a.send(None); p.join()
