"""Fleet health dashboard: the services' Zenoh health feeds as one live table or page.

``model`` (pure: payloads in, fleet state and the one JSON view out), ``render``
(rich table), ``feed`` (Zenoh subscription), ``web`` + ``web_options`` + ``static/``
(``--web``: aiohttp page with WebSocket push), ``cli`` (``companion dashboard``).
"""
