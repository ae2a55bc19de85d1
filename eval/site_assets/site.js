(function(){
'use strict';
function val(row, col){
  var c = row.children[col]; if(!c) return null;
  var v = c.getAttribute('data-v'); if(v===null) v = c.textContent.trim();
  return v;
}
function cmp(a, b, type, dir){
  var ea = (a===null || a===''), eb = (b===null || b==='');
  if(ea || eb) return ea && eb ? 0 : (ea ? 1 : -1);  /* empty cells last, whatever the direction */
  var r;
  if(type==='num'){ r = parseFloat(a) - parseFloat(b); if(isNaN(r)) r = 0; }
  else r = a.localeCompare(b);
  return dir * r;
}
function sortTable(table, col, dir){
  var th = table.tHead.rows[0].children[col], type = th.getAttribute('data-type') || 'num';
  var bodies = Array.prototype.slice.call(table.tBodies);
  bodies.forEach(function(tb){  /* a group's seed rows stay under it, sorted among themselves */
    var rows = Array.prototype.slice.call(tb.rows), head = rows[0], kids = rows.slice(1);
    if(!kids.length || !head.classList.contains('group')) return;
    kids.sort(function(x, y){ return cmp(val(x,col), val(y,col), type, dir); });
    kids.forEach(function(r){ tb.appendChild(r); });
  });
  bodies.sort(function(x, y){ return cmp(val(x.rows[0],col), val(y.rows[0],col), type, dir); });
  bodies.forEach(function(tb){ table.appendChild(tb); });
  Array.prototype.forEach.call(table.tHead.rows[0].children, function(h){ h.setAttribute('aria-sort','none'); });
  th.setAttribute('aria-sort', dir > 0 ? 'ascending' : 'descending');
}
document.querySelectorAll('table.sortable').forEach(function(table){
  var ths = table.tHead.rows[0].children;
  Array.prototype.forEach.call(ths, function(th, i){
    var b = th.querySelector('button.sort'); if(!b) return;
    b.addEventListener('click', function(){
      var cur = th.getAttribute('aria-sort');
      sortTable(table, i, cur === 'ascending' ? -1 : 1);
    });
  });
});
document.querySelectorAll('button.toggle').forEach(function(b){
  b.addEventListener('click', function(){
    var tb = b.closest('tbody'); var open = !tb.classList.toggle('collapsed');
    b.setAttribute('aria-expanded', open ? 'true' : 'false'); b.textContent = open ? '\u25BE' : '\u25B8';
  });
});
function applyKinds(){
  var on = {};
  document.querySelectorAll('input.kind-filter').forEach(function(c){ on[c.value] = c.checked; });
  document.querySelectorAll('[data-kind]').forEach(function(el){
    var k = el.getAttribute('data-kind'); if(!k || !(k in on)) return;
    el.classList.toggle('hidden-kind', !on[k]);
  });
  document.querySelectorAll('.kind-count').forEach(function(el){
    var tables = el.closest('section.suite').querySelectorAll('table.rank tbody tr');
    var n = 0; tables.forEach(function(r){ if(!r.classList.contains('hidden-kind') && !r.closest('.hidden-kind')) n++; });
    el.textContent = n + ' of ' + tables.length + ' rows shown';
  });
}
document.querySelectorAll('input.kind-filter').forEach(function(c){ c.addEventListener('change', applyKinds); });
document.querySelectorAll('select.scen-filter').forEach(function(s){
  s.addEventListener('change', function(){
    var sec = s.closest('section.suite'), v = s.value;
    sec.querySelectorAll('[data-scenario]').forEach(function(el){
      el.classList.toggle('hidden-scen', v !== '' && el.getAttribute('data-scenario') !== v);
    });
  });
});
applyKinds();
document.documentElement.classList.add('js');
})();
