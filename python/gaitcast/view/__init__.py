"""The live view: a local web page that shows a running (or finished) online session.

    follow.py    reads a session folder as it grows (session.csv, session.json, live_log side logs)
    emg.py       sEMG envelopes and channel flags (saturated, flat, repaired) from emg.bin
    snapshot.py  what the page shows at one moment, live or in replay
    server.py    http.server + Server-Sent Events, the page's assets (assets/)
    address.py   [HOST:]PORT, loopback unless asked, bound before the session starts
    launch.py    --view: serve from a process of its own
    client.py    a minimal SSE client (bench viewers, tests)

Nothing here imports the session: the view only reads the files the session writes.
"""
