# The live view's bridge (ehm.live.bridge.LiveParams): scripts/live.py and scripts/run.py --live.
live:
  host: 127.0.0.1          # the WebSocket server binds to loopback: this machine only (--host to change)
  port: 8765               # Foxglove's default port (--port / --live PORT override it; 0 = any free port)
  topic_rate: 50.0         # Hz (wall clock), most messages forwarded per ehm topic (its latest one)
  tracking_rate: 50.0      # Hz, /ehm/live/tracking (the plots' values)
  scene_rate: 20.0         # Hz, /ehm/live/scene and /ehm/live/tf (the arm's 3D scene)
  poll_period: 0.01        # s, the subscriptions are taken in batches this often
  queue_depth: 100         # messages a subscription keeps between two takes (best effort, latest kept)
  message_backlog: 1024    # messages the server buffers per client (the oldest dropped for a slow client)
