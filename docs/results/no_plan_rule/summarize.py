import json, sys, collections
for p in sys.argv[1:]:
    lines = open(p).readlines()
    recs = [json.loads(l) for l in lines if '"trial"' in l]
    if len(sys.argv) and "--first" in p: pass
    c = collections.Counter(r["outcome"] for r in recs)
    dec = c["succeeded"] + c["failed"] + c["aborted"]
    sel = [r["update_ms"]["select"]["median"] for r in recs if r.get("update_ms") and "select" in r["update_ms"]]
    tot = [r["update_ms"]["total"]["median"] for r in recs if r.get("update_ms") and "total" in r["update_ms"]]
    import statistics as st
    print(f"{p}: n={len(recs)} SR={100*c['succeeded']/max(dec,1):.1f} FR={100*c['failed']/max(dec,1):.1f} AR={100*c['aborted']/max(dec,1):.1f} noplan={c['no_motion_plan']} err={c['error']} "
          f"SR_all={100*c['succeeded']/len(recs):.1f} sel={st.median(sel) if sel else 0:.1f} tot={st.median(tot) if tot else 0:.1f}")
