# No callbacks (debugging).
{}
