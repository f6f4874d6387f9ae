"""What a run leaves for people: report.json and report.html, the map picture, tree pictures, the rerun recording and the live page."""
