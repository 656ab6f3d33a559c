"""Hand models and reconstruction for human video (App. A-a): the MANO layer (`hands.mano`)."""
