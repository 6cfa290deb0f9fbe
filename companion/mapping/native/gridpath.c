/*
 * Shortest paths on an 8-connected occupancy grid: Dijkstra (heuristic off) and A* with the
 * octile-distance heuristic, which is admissible and consistent for unit/sqrt(2) step costs
 * (Hart, Nilsson & Raphael 1968; octile distance: Sturtevant 2012, "Benchmarks for Grid-Based
 * Pathfinding"), so both return the same optimal cost. A binary heap with lazy deletion.
 *
 * Cost model: a straight step costs 1 cell, a diagonal sqrt(2). With no_corner_cut a
 * diagonal needs both orthogonal neighbours free (it would graze the blocked cell's corner);
 * without it the moves are those of skimage.graph.MCP_Geometric, for like-for-like costs. Memory comes from the caller (no malloc):
 * dist[n] (double), parent[n] (int32), heap[cap] entries of (key, index), closed[n] bytes.
 */
#include <math.h>
#include <stdint.h>

#define SQRT2 1.41421356237309504880

typedef struct {
  double key;
  int32_t idx;
} entry_t;

static void heap_push(entry_t *h, int64_t *n, double key, int32_t idx) {
  int64_t i = (*n)++;
  while (i > 0) {
    int64_t p = (i - 1) / 2;
    if (h[p].key <= key) break;
    h[i] = h[p];
    i = p;
  }
  h[i].key = key;
  h[i].idx = idx;
}

static entry_t heap_pop(entry_t *h, int64_t *n) {
  entry_t top = h[0], last = h[--(*n)];
  int64_t i = 0;
  for (;;) {
    int64_t c = 2 * i + 1;
    if (c >= *n) break;
    if (c + 1 < *n && h[c + 1].key < h[c].key) c++;
    if (h[c].key >= last.key) break;
    h[i] = h[c];
    i = c;
  }
  h[i] = last;
  return top;
}

static double octile(int32_t r, int32_t c, int32_t gr, int32_t gc) {
  double dr = fabs((double)(r - gr)), dc = fabs((double)(c - gc));
  return (dr > dc ? dr : dc) + (SQRT2 - 1.0) * (dr < dc ? dr : dc);
}

/*
 * blocked[rows*cols]: nonzero = not traversable. Returns the path cost in cells (HUGE_VAL if
 * unreachable, -1 on bad arguments or a full heap); parent[] then holds the tree
 * (parent[start] = -1) and *expanded the number of cells closed.
 */
double gridpath_search(const uint8_t *blocked, int32_t rows, int32_t cols, int32_t start,
                       int32_t goal, int32_t use_heuristic, int32_t no_corner_cut, double *dist, int32_t *parent,
                       uint8_t *closed, entry_t *heap, int64_t heap_cap, int64_t *expanded) {
  static const int8_t DR[8] = {-1, 1, 0, 0, -1, -1, 1, 1};
  static const int8_t DC[8] = {0, 0, -1, 1, -1, 1, -1, 1};
  int64_t n = (int64_t)rows * cols;
  if (rows <= 0 || cols <= 0 || start < 0 || goal < 0 || start >= n || goal >= n) return -1.0;
  for (int64_t i = 0; i < n; i++) {
    dist[i] = HUGE_VAL;
    parent[i] = -1;
    closed[i] = 0;
  }
  *expanded = 0;
  if (blocked[start] || blocked[goal]) return HUGE_VAL;
  int32_t gr = goal / cols, gc = goal % cols;
  int64_t hn = 0;
  dist[start] = 0.0;
  heap_push(heap, &hn, use_heuristic ? octile(start / cols, start % cols, gr, gc) : 0.0, start);
  while (hn > 0) {
    entry_t e = heap_pop(heap, &hn);
    int32_t u = e.idx;
    if (closed[u]) continue;
    closed[u] = 1;
    (*expanded)++;
    if (u == goal) return dist[u];
    int32_t r = u / cols, c = u % cols;
    for (int k = 0; k < 8; k++) {
      int32_t nr = r + DR[k], nc = c + DC[k];
      if (nr < 0 || nc < 0 || nr >= rows || nc >= cols) continue;
      int32_t v = nr * cols + nc;
      if (blocked[v] || closed[v]) continue;
      if (no_corner_cut && k >= 4 && (blocked[r * cols + nc] || blocked[nr * cols + c])) continue;
      double nd = dist[u] + (k >= 4 ? SQRT2 : 1.0);
      if (nd < dist[v]) {
        if (hn >= heap_cap) return -1.0;
        dist[v] = nd;
        parent[v] = u;
        heap_push(heap, &hn, nd + (use_heuristic ? octile(nr, nc, gr, gc) : 0.0), v);
      }
    }
  }
  return HUGE_VAL;
}
