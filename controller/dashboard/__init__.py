"""`graspcell dashboard`: a live web page of every cell on the bus, served by a process that is only a
bus client (docs/dashboard.md).

    feed.py     the bus side: subscriptions, the caches' replies, presence, commands
    board.py    what the page is told: each cell's latest messages and pictures, replayed to new pages
    server.py   HTTP on loopback: the page, its script, a server-sent event stream, the command endpoint
    static/     the page (plain HTML, CSS and JavaScript; nothing fetched from elsewhere)
"""
