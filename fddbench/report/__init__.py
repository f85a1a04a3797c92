"""Results as self-contained web pages: ``fddbench report`` and the leaderboard's page."""
